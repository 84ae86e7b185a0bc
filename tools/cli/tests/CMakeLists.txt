# End-to-end checks of the CLI contract (exit codes, one-line errors, --json), run by CTest.
add_test(NAME "cli: contract"
  COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/cli_contract.sh" $<TARGET_FILE:rmorph>
          "${CMAKE_BINARY_DIR}/assets/default_model.glb" "${CMAKE_BINARY_DIR}/assets/default_example.ply"
          "${CMAKE_CURRENT_BINARY_DIR}/work")
add_test(NAME "cli: train and resume"
  COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/train_resume.sh" $<TARGET_FILE:rmorph> "${CMAKE_CURRENT_BINARY_DIR}/train_work")
