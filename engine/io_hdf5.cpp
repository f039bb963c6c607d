// RAII HDF5 layer (see io_hdf5.hpp).
#include "engine/io_hdf5.hpp"

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace granjet::h5 {
namespace {

void check(herr_t status, const std::string& what) {
  if (status < 0) throw std::runtime_error("HDF5: " + what);
}
hid_t checked(hid_t id, const std::string& what) {
  if (id < 0) throw std::runtime_error("HDF5: " + what);
  return id;
}

// Creation properties shared by every group and dataset: no time stamps
// (equal runs give equal objects), intermediate groups created on demand.
Handle link_props() {
  Handle p(checked(H5Pcreate(H5P_LINK_CREATE), "link props"), H5Pclose);
  H5Pset_create_intermediate_group(p.id(), 1);
  return p;
}
Handle group_props() {
  Handle p(checked(H5Pcreate(H5P_GROUP_CREATE), "group props"), H5Pclose);
  H5Pset_obj_track_times(p.id(), 0);
  return p;
}
Handle dataset_props() {
  Handle p(checked(H5Pcreate(H5P_DATASET_CREATE), "dataset props"), H5Pclose);
  H5Pset_obj_track_times(p.id(), 0);
  return p;
}

Handle string_type(std::size_t n) {
  Handle t(checked(H5Tcopy(H5T_C_S1), "string type"), H5Tclose);
  H5Tset_size(t.id(), std::max<std::size_t>(n, 1));
  H5Tset_strpad(t.id(), H5T_STR_NULLTERM);
  return t;
}

template <class T>
void write_dataset(hid_t parent, const std::string& name, hid_t file_type, hid_t mem_type,
                   const std::vector<T>& data, std::vector<hsize_t> dims) {
  if (dims.empty()) dims = {static_cast<hsize_t>(data.size())};
  hsize_t total = 1;
  for (auto d : dims) total *= d;
  if (total != data.size()) throw std::runtime_error("HDF5: shape mismatch for " + name);
  if (H5Lexists(parent, name.c_str(), H5P_DEFAULT) > 0) H5Ldelete(parent, name.c_str(), H5P_DEFAULT);
  Handle space(checked(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), "space"),
               H5Sclose);
  auto lp = link_props();
  auto dp = dataset_props();
  Handle ds(checked(H5Dcreate2(parent, name.c_str(), file_type, space.id(), lp.id(), dp.id(), H5P_DEFAULT),
                    "create dataset " + name),
            H5Dclose);
  if (total > 0)
    check(H5Dwrite(ds.id(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()), "write " + name);
}

template <class T>
std::vector<T> read_dataset(hid_t parent, const std::string& name, hid_t mem_type,
                            std::vector<hsize_t>* dims_out) {
  Handle ds(checked(H5Dopen2(parent, name.c_str(), H5P_DEFAULT), "no dataset " + name), H5Dclose);
  Handle space(checked(H5Dget_space(ds.id()), "space of " + name), H5Sclose);
  int rank = H5Sget_simple_extent_ndims(space.id());
  std::vector<hsize_t> dims(std::max(rank, 0));
  if (rank > 0) H5Sget_simple_extent_dims(space.id(), dims.data(), nullptr);
  hsize_t total = 1;
  for (auto d : dims) total *= d;
  std::vector<T> out(total);
  if (total > 0)
    check(H5Dread(ds.id(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()), "read " + name);
  if (dims_out) *dims_out = dims;
  return out;
}

void write_attr_raw(hid_t obj, const std::string& name, hid_t type, hid_t space, const void* buf) {
  if (H5Aexists(obj, name.c_str()) > 0) H5Adelete(obj, name.c_str());
  Handle a(checked(H5Acreate2(obj, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), "attr " + name),
           H5Aclose);
  check(H5Awrite(a.id(), type, buf), "write attr " + name);
}

}  // namespace

Handle& Handle::operator=(Handle&& o) noexcept {
  if (this != &o) {
    if (id_ >= 0 && close_) close_(id_);
    id_ = o.id_;
    close_ = o.close_;
    o.id_ = -1;
  }
  return *this;
}
Handle::~Handle() {
  if (id_ >= 0 && close_) close_(id_);
}

Node Node::group(const std::string& path) {
  if (H5Lexists(id(), path.c_str(), H5P_DEFAULT) > 0) return open_group(path);
  auto lp = link_props();
  auto gp = group_props();
  return Node(Handle(checked(H5Gcreate2(id(), path.c_str(), lp.id(), gp.id(), H5P_DEFAULT), "group " + path),
                     H5Gclose));
}
Node Node::open_group(const std::string& path) const {
  return Node(Handle(checked(H5Gopen2(id(), path.c_str(), H5P_DEFAULT), "no group " + path), H5Gclose));
}
bool Node::exists(const std::string& path) const {
  // Walk the path one link at a time: H5Lexists fails on a missing parent.
  std::string acc;
  std::size_t pos = 0;
  if (!path.empty() && path[0] == '/') {
    acc = "/";
    pos = 1;
  }
  while (pos <= path.size()) {
    auto next = path.find('/', pos);
    std::string part = path.substr(pos, next == std::string::npos ? std::string::npos : next - pos);
    if (!part.empty()) {
      acc += (acc.empty() || acc == "/" ? "" : "/") + part;
      if (H5Lexists(id(), acc.c_str(), H5P_DEFAULT) <= 0) return false;
    }
    if (next == std::string::npos) break;
    pos = next + 1;
  }
  return true;
}

static void describe(hid_t parent, const std::string& name, const std::string& unit,
                     const std::string& description) {
  Handle ds(checked(H5Oopen(parent, name.c_str(), H5P_DEFAULT), "open " + name), H5Oclose);
  Node n(std::move(ds));
  n.attr("unit", unit);
  n.attr("description", description);
}

void Node::write(const std::string& name, const std::vector<double>& data, const std::string& unit,
                 const std::string& description, std::vector<hsize_t> dims) {
  write_dataset(id(), name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, data, std::move(dims));
  describe(id(), name, unit, description);
}
void Node::write(const std::string& name, const std::vector<std::int64_t>& data, const std::string& unit,
                 const std::string& description, std::vector<hsize_t> dims) {
  write_dataset(id(), name, H5T_STD_I64LE, H5T_NATIVE_INT64, data, std::move(dims));
  describe(id(), name, unit, description);
}
void Node::write(const std::string& name, const std::vector<std::uint8_t>& data, const std::string& unit,
                 const std::string& description, std::vector<hsize_t> dims) {
  write_dataset(id(), name, H5T_STD_U8LE, H5T_NATIVE_UINT8, data, std::move(dims));
  describe(id(), name, unit, description);
}

std::vector<double> Node::read_double(const std::string& name, std::vector<hsize_t>* dims) const {
  return read_dataset<double>(id(), name, H5T_NATIVE_DOUBLE, dims);
}
std::vector<std::int64_t> Node::read_int(const std::string& name, std::vector<hsize_t>* dims) const {
  return read_dataset<std::int64_t>(id(), name, H5T_NATIVE_INT64, dims);
}

// Strings are variable-length UTF-8, so that h5py reads them as str, not bytes.
static Handle vstring_type() {
  Handle t(checked(H5Tcopy(H5T_C_S1), "string type"), H5Tclose);
  H5Tset_size(t.id(), H5T_VARIABLE);
  H5Tset_cset(t.id(), H5T_CSET_UTF8);
  return t;
}

void Node::attr(const std::string& name, const std::string& value) {
  auto t = vstring_type();
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  const char* p = value.c_str();
  write_attr_raw(id(), name, t.id(), space.id(), &p);
}
void Node::attr(const std::string& name, double value) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  write_attr_raw(id(), name, H5T_NATIVE_DOUBLE, space.id(), &value);
}
void Node::attr(const std::string& name, std::int64_t value) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  write_attr_raw(id(), name, H5T_NATIVE_INT64, space.id(), &value);
}
void Node::attr(const std::string& name, const std::vector<std::string>& values) {
  std::vector<const char*> ptrs;
  for (const auto& v : values) ptrs.push_back(v.c_str());
  if (ptrs.empty()) ptrs.push_back("");  // HDF5 wants a buffer even for zero elements
  auto t = vstring_type();
  hsize_t n = values.size();
  Handle space(values.empty() ? H5Screate(H5S_NULL) : H5Screate_simple(1, &n, nullptr), H5Sclose);
  write_attr_raw(id(), name, t.id(), space.id(), ptrs.data());
}
bool Node::has_attr(const std::string& name) const { return H5Aexists(id(), name.c_str()) > 0; }

std::string Node::attr_string(const std::string& name) const {
  Handle a(checked(H5Aopen(id(), name.c_str(), H5P_DEFAULT), "no attribute " + name), H5Aclose);
  Handle ft(H5Aget_type(a.id()), H5Tclose);
  if (H5Tget_class(ft.id()) != H5T_STRING) throw std::runtime_error("HDF5: attribute " + name + " is not a string");
  if (H5Tis_variable_str(ft.id()) > 0) {
    char* p = nullptr;
    Handle mt(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mt.id(), H5T_VARIABLE);
    H5Tset_cset(mt.id(), H5Tget_cset(ft.id()));  // HDF5 converts no ASCII <-> UTF-8
    check(H5Aread(a.id(), mt.id(), &p), "read attr " + name);
    std::string s = p ? p : "";
    H5free_memory(p);
    return s;
  }
  std::size_t n = H5Tget_size(ft.id());
  std::vector<char> buf(n + 1, '\0');
  auto mt = string_type(n);
  H5Tset_cset(mt.id(), H5Tget_cset(ft.id()));
  check(H5Aread(a.id(), mt.id(), buf.data()), "read attr " + name);
  return std::string(buf.data());
}
double Node::attr_double(const std::string& name) const {
  Handle a(checked(H5Aopen(id(), name.c_str(), H5P_DEFAULT), "no attribute " + name), H5Aclose);
  double v = 0;
  check(H5Aread(a.id(), H5T_NATIVE_DOUBLE, &v), "read attr " + name);
  return v;
}
std::int64_t Node::attr_int(const std::string& name) const {
  Handle a(checked(H5Aopen(id(), name.c_str(), H5P_DEFAULT), "no attribute " + name), H5Aclose);
  std::int64_t v = 0;
  check(H5Aread(a.id(), H5T_NATIVE_INT64, &v), "read attr " + name);
  return v;
}
std::vector<std::string> Node::attr_strings(const std::string& name) const {
  Handle a(checked(H5Aopen(id(), name.c_str(), H5P_DEFAULT), "no attribute " + name), H5Aclose);
  Handle space(H5Aget_space(a.id()), H5Sclose);
  const hssize_t n = H5Sget_simple_extent_npoints(space.id());
  std::vector<char*> ptrs(std::size_t(std::max<hssize_t>(n, 0)), nullptr);
  Handle ft(H5Aget_type(a.id()), H5Tclose);
  auto mt = vstring_type();
  H5Tset_cset(mt.id(), H5Tget_cset(ft.id()));
  if (n > 0) check(H5Aread(a.id(), mt.id(), ptrs.data()), "read attr " + name);
  std::vector<std::string> out;
  for (char* p : ptrs) {
    out.emplace_back(p ? p : "");
    H5free_memory(p);
  }
  return out;
}

std::vector<std::string> Node::children() const {
  std::vector<std::string> names;
  H5Literate(
      id(), H5_INDEX_NAME, H5_ITER_INC, nullptr,
      [](hid_t, const char* name, const H5L_info_t*, void* op) -> herr_t {
        static_cast<std::vector<std::string>*>(op)->emplace_back(name);
        return 0;
      },
      &names);
  std::sort(names.begin(), names.end());
  return names;
}

File File::create(const std::string& path) {
  Handle fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
  H5Pset_obj_track_times(fcpl.id(), 0);
  hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, fcpl.id(), H5P_DEFAULT);
  if (f < 0) throw std::runtime_error("cannot create HDF5 file '" + path + "'");
  return File(Handle(f, H5Fclose));
}
File File::open_read(const std::string& path) {
  if (H5Fis_hdf5(path.c_str()) <= 0) throw std::runtime_error("'" + path + "' is not a readable HDF5 file");
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) throw std::runtime_error("cannot open HDF5 file '" + path + "'");
  return File(Handle(f, H5Fclose));
}
File File::open_rw(const std::string& path) {
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  if (f < 0) throw std::runtime_error("cannot open HDF5 file '" + path + "' for writing");
  return File(Handle(f, H5Fclose));
}
void File::flush() {
  if (valid()) check(H5Fflush(id(), H5F_SCOPE_GLOBAL), "flush");
}
void File::close() { *this = File(); }

void quiet_errors() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

}  // namespace granjet::h5
