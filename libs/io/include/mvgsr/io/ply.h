#pragma once
/// A small generic PLY reader and header writer, the base of the specific formats (3DGS Gaussians
/// in gaussian_ply.h, meshes and point clouds in mesh_io.h).
///
/// Reading parses the header into elements and their properties, then decodes the data of every
/// element (ascii, binary little or big endian) into native-endian rows so that values can be read
/// by (element, row, property) and converted to the type the caller wants. An all-scalar element of
/// a little-endian file on a little-endian host is read in place, without a copy; list properties
/// (face indices) are decoded into `double`, which holds every PLY scalar type exactly.

#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mvgsr/core/check.h"
#include "mvgsr/core/result.h"

namespace mvgsr::ply {

enum class Format { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

/// The eight PLY scalar types.
enum class Type : std::uint8_t {
  kInt8,
  kUInt8,
  kInt16,
  kUInt16,
  kInt32,
  kUInt32,
  kFloat32,
  kFloat64
};

/// The name plyfile and the PLY spec write: "char", "uchar", "short", "ushort", "int", "uint",
/// "float", "double".
[[nodiscard]] std::string_view type_name(Type type);
[[nodiscard]] std::size_t type_size(Type type);
/// Parses a type name; also accepts the sized aliases "int8" ... "float64".
[[nodiscard]] std::optional<Type> parse_type(std::string_view name);
[[nodiscard]] constexpr bool is_float(Type type) {
  return type == Type::kFloat32 || type == Type::kFloat64;
}

struct Property {
  std::string name;
  Type type = Type::kFloat32;  ///< the value type; for lists the type of each item
  bool is_list = false;
  Type count_type = Type::kUInt8;  ///< lists only: type of the leading item count
};

struct Element {
  std::string name;
  std::size_t count = 0;
  std::vector<Property> properties;

  /// Index of the first property with this name.
  [[nodiscard]] std::optional<std::size_t> find(std::string_view property) const;
  [[nodiscard]] bool has_lists() const;
};

struct Header {
  Format format = Format::kBinaryLittleEndian;
  std::vector<std::string> comments;  ///< text of "comment" lines, in order
  std::vector<Element> elements;

  [[nodiscard]] std::optional<std::size_t> find(std::string_view element) const;
};

/// Renders a header the way plyfile (and so the reference 3DGS code) writes it:
/// "ply\nformat binary_little_endian 1.0\n", comments, then "element NAME COUNT\n" and
/// "property TYPE NAME\n" / "property list CTYPE TYPE NAME\n" lines, then "end_header\n".
[[nodiscard]] std::string format_header(const Header& header);

/// A parsed header and the byte offset where the element data starts.
struct ParsedHeader {
  Header header;
  std::size_t data_offset = 0;
};

/// Parses only the header. Errors (kParse): missing "ply" magic, unknown format or keyword,
/// unknown type, a property before any element, no "end_header"; each names `source` and the line.
[[nodiscard]] Result<ParsedHeader> parse_header(std::span<const std::uint8_t> bytes,
                                                std::string_view source);

/// A whole PLY file in memory with typed access to its values.
class PlyFile {
 public:
  /// Reads and decodes a file. Errors: kNotFound / kIo from reading; kParse for a malformed
  /// header or data, naming the file, the element and, for truncated data, the byte counts
  /// ("expected 2480 bytes of vertex data, file has 1000").
  [[nodiscard]] static Result<PlyFile> read(const std::filesystem::path& path);
  /// Decodes bytes already in memory; `source` names them in error messages.
  [[nodiscard]] static Result<PlyFile> parse(std::vector<std::uint8_t> bytes, std::string source);

  [[nodiscard]] const Header& header() const { return header_; }
  [[nodiscard]] const std::string& source() const { return source_; }
  [[nodiscard]] const Element& element(std::size_t elem) const { return header_.elements.at(elem); }
  [[nodiscard]] std::optional<std::size_t> find_element(std::string_view name) const {
    return header_.find(name);
  }

  /// Scalar property `prop` of row `row` of element `elem`, converted with static_cast.
  /// Calling it on a list property or out of range is a bug (checked).
  template <typename T>
  [[nodiscard]] T get(std::size_t elem, std::size_t row, std::size_t prop) const;

  /// The items of list property `prop` in row `row` (checked like `get`).
  [[nodiscard]] std::span<const double> list(std::size_t elem, std::size_t row,
                                             std::size_t prop) const;

  /// All values of one scalar property, converted with static_cast.
  template <typename T>
  [[nodiscard]] std::vector<T> column(std::size_t elem, std::size_t prop) const {
    std::vector<T> out(element(elem).count);
    for (std::size_t r = 0; r < out.size(); ++r) out[r] = get<T>(elem, r, prop);
    return out;
  }

 private:
  static constexpr std::size_t kNone = static_cast<std::size_t>(-1);

  /// Decoded data of one element: scalar properties packed in native-endian fixed-stride rows
  /// (in place in `bytes_` at `file_offset`, or copied into `rows`), list properties separately.
  struct ElementData {
    bool in_file = false;
    std::size_t file_offset = 0;
    std::vector<std::uint8_t> rows;
    std::size_t stride = 0;
    std::vector<std::size_t> offsets;    ///< per property: byte offset in the row, kNone for lists
    std::vector<std::size_t> list_slot;  ///< per property: index into `lists`, kNone for scalars
    struct List {
      std::vector<std::size_t> starts;  ///< count + 1 offsets into `values`
      std::vector<double> values;
    };
    std::vector<List> lists;
  };

  PlyFile() = default;
  [[nodiscard]] const std::uint8_t* row_ptr(std::size_t elem, std::size_t row) const;
  Result<void> decode_binary(std::size_t data_offset);
  Result<void> decode_ascii(std::size_t data_offset);

  std::string source_;
  std::vector<std::uint8_t> bytes_;
  Header header_;
  std::vector<ElementData> data_;
};

/// A stored scalar of PLY type `type` (native byte order) at `p`, converted to T.
template <typename T>
T load_scalar(const std::uint8_t* p, Type type) {
  auto load = [p]<typename S>(S) {
    S v;
    std::memcpy(&v, p, sizeof(S));
    return static_cast<T>(v);
  };
  switch (type) {
    case Type::kInt8:
      return load(std::int8_t{});
    case Type::kUInt8:
      return load(std::uint8_t{});
    case Type::kInt16:
      return load(std::int16_t{});
    case Type::kUInt16:
      return load(std::uint16_t{});
    case Type::kInt32:
      return load(std::int32_t{});
    case Type::kUInt32:
      return load(std::uint32_t{});
    case Type::kFloat32:
      return load(float{});
    case Type::kFloat64:
      return load(double{});
  }
  return T{};
}

template <typename T>
T PlyFile::get(std::size_t elem, std::size_t row, std::size_t prop) const {
  MVGSR_CHECK(elem < data_.size() && row < header_.elements[elem].count, "PLY row out of range");
  const ElementData& d = data_[elem];
  MVGSR_CHECK(prop < d.offsets.size() && d.offsets[prop] != kNone, "not a scalar PLY property");
  return load_scalar<T>(row_ptr(elem, row) + d.offsets[prop],
                        header_.elements[elem].properties[prop].type);
}

/// Appends `value` little-endian to `out` (for writers of binary_little_endian files).
template <typename T>
void append_le(std::vector<std::uint8_t>& out, T value) {
  std::uint8_t b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) {
    for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
  }
  out.insert(out.end(), b, b + sizeof(T));
}

}  // namespace mvgsr::ply
