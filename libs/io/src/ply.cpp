#include "mvgsr/io/ply.h"

#include <fmt/core.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <limits>

#include "mvgsr/core/fs.h"

namespace mvgsr::ply {

namespace {

struct TypeInfo {
  Type type;
  std::string_view name;   // the classic name, written by plyfile
  std::string_view alias;  // the sized name, also legal in headers
  std::size_t size;
};

constexpr std::array<TypeInfo, 8> kTypes = {{
    {Type::kInt8, "char", "int8", 1},
    {Type::kUInt8, "uchar", "uint8", 1},
    {Type::kInt16, "short", "int16", 2},
    {Type::kUInt16, "ushort", "uint16", 2},
    {Type::kInt32, "int", "int32", 4},
    {Type::kUInt32, "uint", "uint32", 4},
    {Type::kFloat32, "float", "float32", 4},
    {Type::kFloat64, "double", "float64", 8},
}};

const TypeInfo& info(Type type) {
  return kTypes[static_cast<std::size_t>(type)];
}

std::vector<std::string_view> split_ws(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    const std::size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
    if (i > start) out.push_back(line.substr(start, i - start));
  }
  return out;
}

bool parse_size(std::string_view s, std::size_t& out) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

bool host_differs(Format format) {
  if (format == Format::kAscii) return false;
  const bool file_little = format == Format::kBinaryLittleEndian;
  return file_little != (std::endian::native == std::endian::little);
}

/// a * b as text, without overflowing for absurd counts in corrupt headers.
std::string product_text(std::size_t a, std::size_t b) {
  if (b != 0 && a > std::numeric_limits<std::size_t>::max() / b)
    return fmt::format("more than {}", std::numeric_limits<std::size_t>::max());
  return std::to_string(a * b);
}

void swap_bytes(std::uint8_t* p, std::size_t n) {
  // Fixed sizes (PLY types are 1, 2, 4 or 8 bytes) keep GCC's overflow analysis quiet.
  switch (n) {
    case 2:
      std::swap(p[0], p[1]);
      break;
    case 4:
      std::swap(p[0], p[3]);
      std::swap(p[1], p[2]);
      break;
    case 8:
      std::swap(p[0], p[7]);
      std::swap(p[1], p[6]);
      std::swap(p[2], p[5]);
      std::swap(p[3], p[4]);
      break;
    default:
      break;
  }
}

/// Value of a stored scalar (native byte order) as double; exact for every PLY type.
double as_double(const std::uint8_t* p, Type type) {
  return load_scalar<double>(p, type);
}

/// Parses one ascii token as `type` and stores it in native byte order at `out`.
bool parse_ascii_value(std::string_view tok, Type type, std::uint8_t* out) {
  if (!tok.empty() && tok.front() == '+') tok.remove_prefix(1);
  const char* b = tok.data();
  const char* e = tok.data() + tok.size();
  if (type == Type::kFloat32) {
    float v = 0;
    const auto r = std::from_chars(b, e, v);
    // from_chars reports out-of-range for subnormals and huge values; accept them as the
    // nearest representable value like strtof does.
    if (r.ptr != e) return false;
    if (r.ec == std::errc::result_out_of_range)
      v = std::strtof(std::string(tok).c_str(), nullptr);
    else if (r.ec != std::errc())
      return false;
    std::memcpy(out, &v, 4);
    return true;
  }
  if (type == Type::kFloat64) {
    double v = 0;
    const auto r = std::from_chars(b, e, v);
    if (r.ptr != e) return false;
    if (r.ec == std::errc::result_out_of_range)
      v = std::strtod(std::string(tok).c_str(), nullptr);
    else if (r.ec != std::errc())
      return false;
    std::memcpy(out, &v, 8);
    return true;
  }
  std::int64_t v = 0;
  const auto r = std::from_chars(b, e, v);
  if (r.ec != std::errc() || r.ptr != e) {
    // Some writers print integers as "3.000000": accept integral decimals.
    double d = 0;
    const auto rd = std::from_chars(b, e, d);
    if (rd.ec != std::errc() || rd.ptr != e || d != std::floor(d) || std::abs(d) > 9.0e15)
      return false;
    v = static_cast<std::int64_t>(d);
  }
  auto store = [&]<typename S>(S) {
    if (v < static_cast<std::int64_t>(std::numeric_limits<S>::min()) ||
        v > static_cast<std::int64_t>(std::numeric_limits<S>::max()))
      return false;
    const S s = static_cast<S>(v);
    std::memcpy(out, &s, sizeof(S));
    return true;
  };
  switch (type) {
    case Type::kInt8:
      return store(std::int8_t{});
    case Type::kUInt8:
      return store(std::uint8_t{});
    case Type::kInt16:
      return store(std::int16_t{});
    case Type::kUInt16:
      return store(std::uint16_t{});
    case Type::kInt32:
      return store(std::int32_t{});
    case Type::kUInt32:
      return store(std::uint32_t{});
    default:
      return false;
  }
}

/// Walks the whitespace-separated tokens of an ascii body.
class Tokenizer {
 public:
  Tokenizer(std::span<const std::uint8_t> bytes, std::size_t pos) : bytes_(bytes), pos_(pos) {}
  std::optional<std::string_view> next() {
    while (pos_ < bytes_.size() && is_space(bytes_[pos_])) ++pos_;
    if (pos_ >= bytes_.size()) return std::nullopt;
    const std::size_t start = pos_;
    while (pos_ < bytes_.size() && !is_space(bytes_[pos_])) ++pos_;
    return std::string_view(reinterpret_cast<const char*>(bytes_.data()) + start, pos_ - start);
  }

 private:
  static bool is_space(std::uint8_t c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
  std::span<const std::uint8_t> bytes_;
  std::size_t pos_;
};

}  // namespace

std::string_view type_name(Type type) {
  return info(type).name;
}
std::size_t type_size(Type type) {
  return info(type).size;
}

std::optional<Type> parse_type(std::string_view name) {
  for (const auto& t : kTypes)
    if (t.name == name || t.alias == name) return t.type;
  return std::nullopt;
}

std::optional<std::size_t> Element::find(std::string_view property) const {
  for (std::size_t i = 0; i < properties.size(); ++i)
    if (properties[i].name == property) return i;
  return std::nullopt;
}

bool Element::has_lists() const {
  return std::any_of(properties.begin(), properties.end(),
                     [](const Property& p) { return p.is_list; });
}

std::optional<std::size_t> Header::find(std::string_view element) const {
  for (std::size_t i = 0; i < elements.size(); ++i)
    if (elements[i].name == element) return i;
  return std::nullopt;
}

std::string format_header(const Header& header) {
  std::string out = "ply\nformat ";
  switch (header.format) {
    case Format::kAscii:
      out += "ascii";
      break;
    case Format::kBinaryLittleEndian:
      out += "binary_little_endian";
      break;
    case Format::kBinaryBigEndian:
      out += "binary_big_endian";
      break;
  }
  out += " 1.0\n";
  for (const auto& c : header.comments) out += "comment " + c + "\n";
  for (const auto& e : header.elements) {
    out += fmt::format("element {} {}\n", e.name, e.count);
    for (const auto& p : e.properties) {
      if (p.is_list)
        out += fmt::format("property list {} {} {}\n", type_name(p.count_type), type_name(p.type),
                           p.name);
      else
        out += fmt::format("property {} {}\n", type_name(p.type), p.name);
    }
  }
  out += "end_header\n";
  return out;
}

Result<ParsedHeader> parse_header(std::span<const std::uint8_t> bytes, std::string_view source) {
  const std::string_view text(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  auto error = [&](int line_no, const std::string& what) {
    return fail(ErrorCode::kParse,
                fmt::format("{}: PLY header line {}: {}", source, line_no, what));
  };
  ParsedHeader out;
  std::size_t pos = 0;
  int line_no = 0;
  bool have_format = false;
  while (true) {
    const std::size_t nl = text.find('\n', pos);
    if (nl == std::string_view::npos) {
      if (line_no == 0)
        return fail(ErrorCode::kParse,
                    std::string(source) + ": not a PLY file (empty or no header line)");
      return fail(ErrorCode::kParse, std::string(source) + ": PLY header has no end_header line");
    }
    std::string_view line = text.substr(pos, nl - pos);
    pos = nl + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line_no == 1) {
      if (line != "ply")
        return fail(ErrorCode::kParse,
                    std::string(source) + ": not a PLY file (first line is not 'ply')");
      continue;
    }
    const auto tok = split_ws(line);
    if (tok.empty()) continue;
    const std::string_view key = tok[0];
    if (key == "end_header") {
      if (!have_format) return error(line_no, "no format line before end_header");
      out.data_offset = pos;
      return out;
    }
    if (key == "comment") {
      const std::size_t at = line.find("comment") + 7;
      std::string_view rest = line.substr(at);
      if (!rest.empty() && rest.front() == ' ') rest.remove_prefix(1);
      out.header.comments.emplace_back(rest);
    } else if (key == "obj_info") {
      // Free-form metadata; nothing we use.
    } else if (key == "format") {
      if (tok.size() != 3) return error(line_no, "expected 'format <type> <version>'");
      if (tok[1] == "ascii")
        out.header.format = Format::kAscii;
      else if (tok[1] == "binary_little_endian")
        out.header.format = Format::kBinaryLittleEndian;
      else if (tok[1] == "binary_big_endian")
        out.header.format = Format::kBinaryBigEndian;
      else
        return error(line_no, fmt::format("unknown format '{}'", tok[1]));
      have_format = true;
    } else if (key == "element") {
      Element e;
      if (tok.size() != 3 || !parse_size(tok[2], e.count))
        return error(line_no, "expected 'element <name> <count>'");
      e.name = tok[1];
      out.header.elements.push_back(std::move(e));
    } else if (key == "property") {
      if (out.header.elements.empty()) return error(line_no, "property before any element");
      Property p;
      if (tok.size() >= 2 && tok[1] == "list") {
        if (tok.size() != 5)
          return error(line_no, "expected 'property list <count type> <item type> <name>'");
        const auto ct = parse_type(tok[2]);
        const auto it = parse_type(tok[3]);
        if (!ct || is_float(*ct))
          return error(line_no, fmt::format("bad list count type '{}'", tok[2]));
        if (!it) return error(line_no, fmt::format("unknown type '{}'", tok[3]));
        p.is_list = true;
        p.count_type = *ct;
        p.type = *it;
        p.name = tok[4];
      } else {
        if (tok.size() != 3) return error(line_no, "expected 'property <type> <name>'");
        const auto t = parse_type(tok[1]);
        if (!t) return error(line_no, fmt::format("unknown type '{}'", tok[1]));
        p.type = *t;
        p.name = tok[2];
      }
      out.header.elements.back().properties.push_back(std::move(p));
    } else {
      return error(line_no, fmt::format("unknown keyword '{}'", key));
    }
  }
}

Result<PlyFile> PlyFile::read(const std::filesystem::path& path) {
  auto bytes = MVGSR_TRY(read_file_bytes(path));
  return parse(std::move(bytes), path.string());
}

Result<PlyFile> PlyFile::parse(std::vector<std::uint8_t> bytes, std::string source) {
  PlyFile file;
  file.source_ = std::move(source);
  file.bytes_ = std::move(bytes);
  auto parsed = MVGSR_TRY(parse_header(file.bytes_, file.source_));
  file.header_ = std::move(parsed.header);
  // Layout of each element's native rows.
  for (const auto& e : file.header_.elements) {
    ElementData d;
    for (const auto& p : e.properties) {
      if (p.is_list) {
        d.offsets.push_back(kNone);
        d.list_slot.push_back(d.lists.size());
        d.lists.emplace_back();
      } else {
        d.offsets.push_back(d.stride);
        d.list_slot.push_back(kNone);
        d.stride += type_size(p.type);
      }
    }
    file.data_.push_back(std::move(d));
  }
  if (file.header_.format == Format::kAscii) {
    MVGSR_TRY_VOID(file.decode_ascii(parsed.data_offset));
  } else {
    MVGSR_TRY_VOID(file.decode_binary(parsed.data_offset));
  }
  return file;
}

const std::uint8_t* PlyFile::row_ptr(std::size_t elem, std::size_t row) const {
  const ElementData& d = data_[elem];
  const std::uint8_t* base = d.in_file ? bytes_.data() + d.file_offset : d.rows.data();
  return base + row * d.stride;
}

std::span<const double> PlyFile::list(std::size_t elem, std::size_t row, std::size_t prop) const {
  MVGSR_CHECK(elem < data_.size() && row < header_.elements[elem].count, "PLY row out of range");
  const ElementData& d = data_[elem];
  MVGSR_CHECK(prop < d.list_slot.size() && d.list_slot[prop] != kNone, "not a PLY list property");
  const auto& l = d.lists[d.list_slot[prop]];
  return std::span<const double>(l.values).subspan(l.starts[row],
                                                   l.starts[row + 1] - l.starts[row]);
}

Result<void> PlyFile::decode_binary(std::size_t data_offset) {
  const bool swap = host_differs(header_.format);
  std::size_t pos = data_offset;
  for (std::size_t ei = 0; ei < header_.elements.size(); ++ei) {
    const Element& e = header_.elements[ei];
    ElementData& d = data_[ei];
    const std::size_t left = bytes_.size() - pos;
    if (!e.has_lists()) {
      if (d.stride > 0 && e.count > left / d.stride) {
        return fail(
            ErrorCode::kParse,
            fmt::format(
                "{}: truncated: expected {} bytes of {} data ({} rows of {} bytes), file has {}",
                source_, product_text(e.count, d.stride), e.name, e.count, d.stride, left));
      }
      const std::size_t need = e.count * d.stride;
      if (!swap) {
        d.in_file = true;
        d.file_offset = pos;
      } else {
        d.rows.assign(bytes_.begin() + static_cast<std::ptrdiff_t>(pos),
                      bytes_.begin() + static_cast<std::ptrdiff_t>(pos + need));
        for (std::size_t r = 0; r < e.count; ++r)
          for (std::size_t p = 0; p < e.properties.size(); ++p)
            swap_bytes(d.rows.data() + r * d.stride + d.offsets[p],
                       type_size(e.properties[p].type));
      }
      pos += need;
      continue;
    }
    // Rows of variable size: every row holds at least its scalars and one count per list.
    std::size_t min_row = d.stride;
    for (const auto& p : e.properties)
      if (p.is_list) min_row += type_size(p.count_type);
    if (e.count > left / min_row) {
      return fail(ErrorCode::kParse,
                  fmt::format("{}: truncated: {} rows of {} need at least {} bytes, file has {}",
                              source_, e.count, e.name, product_text(e.count, min_row), left));
    }
    d.rows.resize(e.count * d.stride);
    for (auto& l : d.lists) {
      l.starts.reserve(e.count + 1);
      l.starts.push_back(0);
    }
    std::uint8_t tmp[8];
    for (std::size_t r = 0; r < e.count; ++r) {
      for (std::size_t pi = 0; pi < e.properties.size(); ++pi) {
        const Property& p = e.properties[pi];
        auto truncated = [&] {
          return fail(ErrorCode::kParse,
                      fmt::format("{}: truncated: {} data ends in row {} of {} (property {})",
                                  source_, e.name, r, e.count, p.name));
        };
        if (!p.is_list) {
          const std::size_t sz = type_size(p.type);
          if (bytes_.size() - pos < sz) return truncated();
          std::uint8_t* dst = d.rows.data() + r * d.stride + d.offsets[pi];
          std::memcpy(dst, bytes_.data() + pos, sz);
          if (swap) swap_bytes(dst, sz);
          pos += sz;
          continue;
        }
        const std::size_t csz = type_size(p.count_type);
        if (bytes_.size() - pos < csz) return truncated();
        std::memcpy(tmp, bytes_.data() + pos, csz);
        if (swap) swap_bytes(tmp, csz);
        pos += csz;
        const double n_d = as_double(tmp, p.count_type);
        if (n_d < 0)
          return fail(ErrorCode::kParse, fmt::format("{}: {} row {}: negative list length for {}",
                                                     source_, e.name, r, p.name));
        const auto n = static_cast<std::size_t>(n_d);
        const std::size_t isz = type_size(p.type);
        if ((bytes_.size() - pos) / isz < n) return truncated();
        auto& l = d.lists[d.list_slot[pi]];
        for (std::size_t k = 0; k < n; ++k) {
          std::memcpy(tmp, bytes_.data() + pos, isz);
          if (swap) swap_bytes(tmp, isz);
          l.values.push_back(as_double(tmp, p.type));
          pos += isz;
        }
        l.starts.push_back(l.values.size());
      }
    }
  }
  return ok();
}

Result<void> PlyFile::decode_ascii(std::size_t data_offset) {
  Tokenizer tokens(bytes_, data_offset);
  std::uint8_t tmp[8];
  for (std::size_t ei = 0; ei < header_.elements.size(); ++ei) {
    const Element& e = header_.elements[ei];
    ElementData& d = data_[ei];
    // An ascii value takes at least two bytes (digit + separator): refuse absurd counts early.
    const std::size_t min_values = e.properties.size();
    if (min_values > 0 && e.count > bytes_.size() / (2 * min_values) + 1) {
      return fail(ErrorCode::kParse,
                  fmt::format("{}: truncated: ascii {} data for {} rows cannot fit in {} bytes",
                              source_, e.name, e.count, bytes_.size()));
    }
    d.rows.resize(e.count * d.stride);
    for (auto& l : d.lists) {
      l.starts.reserve(e.count + 1);
      l.starts.push_back(0);
    }
    for (std::size_t r = 0; r < e.count; ++r) {
      for (std::size_t pi = 0; pi < e.properties.size(); ++pi) {
        const Property& p = e.properties[pi];
        auto value = [&](Type type, std::uint8_t* out) -> Result<void> {
          const auto tok = tokens.next();
          if (!tok)
            return fail(
                ErrorCode::kParse,
                fmt::format("{}: truncated: ascii {} data ends in row {} of {} (property {})",
                            source_, e.name, r, e.count, p.name));
          if (!parse_ascii_value(*tok, type, out))
            return fail(ErrorCode::kParse,
                        fmt::format("{}: {} row {}: cannot read '{}' as {} for property {}",
                                    source_, e.name, r, *tok, type_name(type), p.name));
          return ok();
        };
        if (!p.is_list) {
          MVGSR_TRY_VOID(value(p.type, d.rows.data() + r * d.stride + d.offsets[pi]));
          continue;
        }
        MVGSR_TRY_VOID(value(p.count_type, tmp));
        const double n_d = as_double(tmp, p.count_type);
        if (n_d < 0)
          return fail(ErrorCode::kParse, fmt::format("{}: {} row {}: negative list length for {}",
                                                     source_, e.name, r, p.name));
        auto& l = d.lists[d.list_slot[pi]];
        for (std::size_t k = 0; k < static_cast<std::size_t>(n_d); ++k) {
          MVGSR_TRY_VOID(value(p.type, tmp));
          l.values.push_back(as_double(tmp, p.type));
        }
        l.starts.push_back(l.values.size());
      }
    }
  }
  return ok();
}

}  // namespace mvgsr::ply
