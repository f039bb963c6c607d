// Thin RAII layer over the HDF5 C API: the few calls granjet's files need
// (SPEC §11 layout), with `unit` and `description` on every dataset and
// object time stamps off so that equal runs give equal datasets.
#pragma once
#include <hdf5.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace granjet::h5 {

/// Owns one hid_t and closes it with the matching H5*close.
class Handle {
 public:
  Handle() = default;
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Handle& operator=(Handle&& o) noexcept;
  ~Handle();
  hid_t id() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

/// A group or file: the node datasets and attributes hang from.
class Node {
 public:
  Node() = default;
  explicit Node(Handle h) : h_(std::move(h)) {}
  hid_t id() const { return h_.id(); }
  bool valid() const { return h_.valid(); }

  Node group(const std::string& path);        // creates intermediate groups
  Node open_group(const std::string& path) const;  // throws if missing
  bool exists(const std::string& path) const;

  // Datasets. dims empty = 1D of data.size(); otherwise the shape.
  void write(const std::string& name, const std::vector<double>& data, const std::string& unit,
             const std::string& description, std::vector<hsize_t> dims = {});
  void write(const std::string& name, const std::vector<std::int64_t>& data, const std::string& unit,
             const std::string& description, std::vector<hsize_t> dims = {});
  void write(const std::string& name, const std::vector<std::uint8_t>& data, const std::string& unit,
             const std::string& description, std::vector<hsize_t> dims = {});

  std::vector<double> read_double(const std::string& name, std::vector<hsize_t>* dims = nullptr) const;
  std::vector<std::int64_t> read_int(const std::string& name, std::vector<hsize_t>* dims = nullptr) const;

  // Attributes on this node.
  void attr(const std::string& name, const std::string& value);
  void attr(const std::string& name, double value);
  void attr(const std::string& name, std::int64_t value);
  void attr(const std::string& name, const std::vector<std::string>& values);
  bool has_attr(const std::string& name) const;
  std::string attr_string(const std::string& name) const;
  double attr_double(const std::string& name) const;
  std::int64_t attr_int(const std::string& name) const;
  std::vector<std::string> attr_strings(const std::string& name) const;

  std::vector<std::string> children() const;  // names of links, sorted

 private:
  Handle h_;
};

/// A file. create() truncates; open_read() throws std::runtime_error with
/// the file's name if it is not a readable HDF5 file.
class File : public Node {
 public:
  static File create(const std::string& path);
  static File open_read(const std::string& path);
  static File open_rw(const std::string& path);
  void flush();
  void close();
  File() = default;

 private:
  explicit File(Handle h) : Node(std::move(h)) {}
};

/// Silences HDF5's automatic error stack printing for this process.
void quiet_errors();

}  // namespace granjet::h5
