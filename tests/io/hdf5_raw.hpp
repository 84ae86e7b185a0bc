// Raw libhdf5 dataset writers shared by tests/io/test_statismo.cpp (files with known content, written
// independently of rmorph's own statismo writer) and tools/fuzz/make_statismo_corpus.cpp (the broken-file
// corpus). Header-only, plain libhdf5; each returns false when HDF5 refuses.
#pragma once

#include <hdf5.h>

#include <string>
#include <vector>

namespace rmorph::test::hdf5 {

/// Dataset `path` (intermediate groups created) of `type`, rank 0 (empty dims) or more, from `data`
/// (nullptr: no data written, e.g. a chunked dataset left unallocated). `dcpl`: creation properties.
inline bool put(hid_t file, const std::string& path, hid_t type, const std::vector<hsize_t>& dims, const void* data,
                hid_t dcpl = H5P_DEFAULT) {
  const hid_t space = dims.empty() ? H5Screate(H5S_SCALAR)
                                   : H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  const hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  const hid_t d = H5Dcreate2(file, path.c_str(), type, space, lcpl, dcpl, H5P_DEFAULT);
  const bool ok = d >= 0 && (data == nullptr || H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) >= 0);
  if (d >= 0) H5Dclose(d);
  H5Pclose(lcpl);
  H5Sclose(space);
  return ok;
}

/// A fixed-length NUL-terminated string of shape (1,), as scalismo-faces writes them.
inline bool put_string(hid_t file, const std::string& path, const std::string& s) {
  const hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, s.size() + 1);
  const bool ok = put(file, path, t, {1}, s.c_str());
  H5Tclose(t);
  return ok;
}

}  // namespace rmorph::test::hdf5
