# End-to-end checks of the CLI contract (exit codes, one-line errors, --json), run by CTest. The sanitizer
# build (RMORPH_SANITIZE) passes "quick" to each script: the same CLI paths on lighter data, the heavy
# steps left to the Release run (each script's header says what).
add_test(NAME "cli: contract"
  COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/cli_contract.sh" $<TARGET_FILE:rmorph>
          "${CMAKE_BINARY_DIR}/assets/default_model.glb" "${CMAKE_BINARY_DIR}/assets/default_example.ply"
          "${CMAKE_CURRENT_BINARY_DIR}/work" $<$<BOOL:${RMORPH_SANITIZE}>:quick>)
# `rmorph eval` against the same measures computed apart from core/eval (issue 20).
add_test(NAME "cli: eval figures"
  COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/eval_figures.sh" $<TARGET_FILE:rmorph> $<TARGET_FILE:rmorph_measure_model>
          "${CMAKE_CURRENT_BINARY_DIR}/eval_work" $<$<BOOL:${RMORPH_SANITIZE}>:quick>)
add_test(NAME "cli: train and resume"
  COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/train_resume.sh" $<TARGET_FILE:rmorph> "${CMAKE_CURRENT_BINARY_DIR}/train_work"
          $<$<BOOL:${RMORPH_SANITIZE}>:quick>)
# Every command on the real scans of ../shared/data/scans with the default model (issue 17); skipped,
# visibly, where that folder is absent (a user's clone).
add_test(NAME "cli: real scans"
  COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/real_scans.sh" $<TARGET_FILE:rmorph> $<TARGET_FILE:rmorph_measure_real>
          "${CMAKE_BINARY_DIR}/assets/default_model.glb" "${PROJECT_SOURCE_DIR}/../shared/data/scans"
          "${PROJECT_SOURCE_DIR}/../shared/data/ict-face/landmarks.json" "${CMAKE_CURRENT_BINARY_DIR}/real_work"
          $<$<BOOL:${RMORPH_SANITIZE}>:quick>)
set_tests_properties("cli: real scans" PROPERTIES SKIP_RETURN_CODE 77)
