#include "mvgsr/features/safetensors.h"

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

#include "mvgsr/core/fs.h"

namespace mvgsr::features {

static_assert(std::endian::native == std::endian::little,
              "safetensors IO assumes a little-endian host");

namespace {

/// Bytes per element of every dtype the format defines (so that offsets of tensors we cannot
/// convert are still validated); 0 for names the format does not define.
std::size_t element_size(std::string_view dtype) {
  if (dtype == "F64" || dtype == "I64" || dtype == "U64") return 8;
  if (dtype == "F32" || dtype == "I32" || dtype == "U32") return 4;
  if (dtype == "F16" || dtype == "BF16" || dtype == "I16" || dtype == "U16") return 2;
  if (dtype == "I8" || dtype == "U8" || dtype == "BOOL" || dtype == "F8_E4M3" || dtype == "F8_E5M2")
    return 1;
  return 0;
}

std::int64_t numel_of(std::span<const std::int64_t> shape) {
  std::int64_t n = 1;
  for (const auto d : shape) n *= d;
  return n;
}

// Largest header the reference implementation accepts (100 MB); anything bigger is garbage.
constexpr std::uint64_t kMaxHeaderBytes = 100'000'000;

}  // namespace

std::string_view to_string(TensorDtype dtype) {
  switch (dtype) {
    case TensorDtype::kF32:
      return "F32";
    case TensorDtype::kF16:
      return "F16";
    case TensorDtype::kBF16:
      return "BF16";
    case TensorDtype::kF64:
      return "F64";
  }
  return "?";
}

std::int64_t Tensor::numel() const {
  return numel_of(shape);
}

std::string shape_string(std::span<const std::int64_t> shape) {
  std::string s = "(";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    if (i > 0) s += ", ";
    s += std::to_string(shape[i]);
  }
  return s + (shape.size() == 1 ? ",)" : ")");
}

float half_to_float(std::uint16_t h) {
  const std::uint32_t sign = static_cast<std::uint32_t>(h & 0x8000u) << 16;
  const std::uint32_t exp = (h >> 10) & 0x1fu;
  const std::uint32_t mant = h & 0x3ffu;
  if (exp == 0) {  // zero or subnormal: mant · 2^-24
    const float v = static_cast<float>(mant) * 5.9604644775390625e-8f;
    return std::bit_cast<float>(std::bit_cast<std::uint32_t>(v) | sign);
  }
  if (exp == 31) return std::bit_cast<float>(sign | 0x7f800000u | (mant << 13));
  return std::bit_cast<float>(sign | ((exp + 112) << 23) | (mant << 13));
}

std::uint16_t float_to_half(float f) {
  const std::uint32_t x = std::bit_cast<std::uint32_t>(f);
  const auto sign = static_cast<std::uint16_t>((x >> 16) & 0x8000u);
  const std::uint32_t a = x & 0x7fffffffu;
  if (a >= 0x7f800000u)  // Inf, or NaN kept quiet
    return static_cast<std::uint16_t>(sign | 0x7c00u | (a > 0x7f800000u ? 0x200u : 0u));
  if (a >= 0x477ff000u) return static_cast<std::uint16_t>(sign | 0x7c00u);  // rounds past 65504
  if (a < 0x38800000u) {  // below the smallest normal half: subnormal, exact ·2^24 then RNE
    const float scaled = std::bit_cast<float>(a) * 16777216.0f;
    return static_cast<std::uint16_t>(sign | static_cast<std::uint32_t>(std::nearbyint(scaled)));
  }
  std::uint32_t h = ((((a >> 23) - 112) << 10) | ((a & 0x7fffffu) >> 13));
  const std::uint32_t rest = a & 0x1fffu;
  if (rest > 0x1000u || (rest == 0x1000u && (h & 1u) != 0)) ++h;  // a carry bumps the exponent
  return static_cast<std::uint16_t>(sign | h);
}

float bf16_to_float(std::uint16_t b) {
  return std::bit_cast<float>(static_cast<std::uint32_t>(b) << 16);
}

std::uint16_t float_to_bf16(float f) {
  const std::uint32_t x = std::bit_cast<std::uint32_t>(f);
  if ((x & 0x7fffffffu) > 0x7f800000u) return static_cast<std::uint16_t>((x >> 16) | 0x40u);
  return static_cast<std::uint16_t>((x + 0x7fffu + ((x >> 16) & 1u)) >> 16);
}

Result<SafetensorsFile> SafetensorsFile::open(const std::filesystem::path& path) {
  const std::string src = path.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    return fail(ErrorCode::kNotFound, src + ": no such safetensors file");
  const std::uint64_t file_size = std::filesystem::file_size(path, ec);
  if (ec) return fail(ErrorCode::kIo, src + ": cannot stat: " + ec.message());
  std::ifstream in(path, std::ios::binary);
  if (!in) return fail(ErrorCode::kIo, src + ": cannot open");
  std::uint8_t len_bytes[8];
  if (file_size < 8 || !in.read(reinterpret_cast<char*>(len_bytes), 8))
    return fail(ErrorCode::kParse, src + ": truncated safetensors file (no 8-byte header length)");
  std::uint64_t header_len = 0;
  std::memcpy(&header_len, len_bytes, 8);
  if (header_len > kMaxHeaderBytes)
    return fail(ErrorCode::kParse, src + ": safetensors header length " +
                                       std::to_string(header_len) + " is implausible");
  if (8 + header_len > file_size)
    return fail(ErrorCode::kParse, src + ": truncated safetensors file (header of " +
                                       std::to_string(header_len) + " bytes, file has " +
                                       std::to_string(file_size) + ")");
  std::string text(header_len, '\0');
  if (!in.read(text.data(), static_cast<std::streamsize>(header_len)))
    return fail(ErrorCode::kIo, src + ": cannot read the safetensors header");
  const Json header = MVGSR_TRY(parse_json(text, src + " (safetensors header)"));
  if (!header.is_object())
    return fail(ErrorCode::kParse, src + ": safetensors header is not a JSON object");

  SafetensorsFile file;
  file.path_ = path;
  file.data_start_ = 8 + header_len;
  const std::uint64_t data_size = file_size - file.data_start_;
  for (const auto& [name, entry] : header.items()) {
    if (name == "__metadata__") {
      if (!entry.is_object())
        return fail(ErrorCode::kParse, src + ": __metadata__ is not an object");
      file.metadata_ = entry;
      continue;
    }
    const std::string where = src + ": tensor '" + name + "'";
    if (!entry.is_object()) return fail(ErrorCode::kParse, where + ": entry is not an object");
    const auto dtype = entry.find("dtype");
    const auto shape = entry.find("shape");
    const auto offsets = entry.find("data_offsets");
    if (dtype == entry.end() || !dtype->is_string())
      return fail(ErrorCode::kParse, where + ": missing or non-string \"dtype\"");
    if (shape == entry.end() || !shape->is_array())
      return fail(ErrorCode::kParse, where + ": missing or non-array \"shape\"");
    if (offsets == entry.end() || !offsets->is_array() || offsets->size() != 2 ||
        !(*offsets)[0].is_number_unsigned() || !(*offsets)[1].is_number_unsigned())
      return fail(ErrorCode::kParse, where + ": \"data_offsets\" must be two unsigned integers");
    TensorInfo info;
    info.dtype = dtype->get<std::string>();
    const std::size_t esize = element_size(info.dtype);
    if (esize == 0) return fail(ErrorCode::kParse, where + ": unknown dtype '" + info.dtype + "'");
    // The byte count of the shape, with every product checked: a shape whose count wraps
    // (2^62 F32 elements: 0 bytes in 64 bits) must not pass the offsets check.
    std::uint64_t expected = esize;
    for (const auto& d : *shape) {
      if (!d.is_number_unsigned())
        return fail(ErrorCode::kParse, where + ": shape entries must be unsigned integers");
      const auto dim = d.get<std::uint64_t>();
      if (dim > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()) ||
          __builtin_mul_overflow(expected, dim, &expected))
        return fail(ErrorCode::kParse, where + ": shape " + shape->dump() + " overflows 64 bits");
      info.shape.push_back(static_cast<std::int64_t>(dim));
    }
    info.begin = (*offsets)[0].get<std::uint64_t>();
    info.end = (*offsets)[1].get<std::uint64_t>();
    if (info.end < info.begin)
      return fail(ErrorCode::kParse, where + ": data_offsets end before they begin");
    if (info.end - info.begin != expected)
      return fail(ErrorCode::kParse, where + ": " + std::to_string(info.end - info.begin) +
                                         " bytes for shape " + shape_string(info.shape) + " of " +
                                         info.dtype + " (expected " + std::to_string(expected) +
                                         ")");
    if (info.end > data_size)
      return fail(ErrorCode::kParse, where + ": truncated file (data ends at byte " +
                                         std::to_string(file.data_start_ + info.end) +
                                         ", the file has " + std::to_string(file_size) + ")");
    file.entries_.emplace(name, std::move(info));
  }
  return file;
}

bool SafetensorsFile::contains(std::string_view name) const {
  return entries_.find(name) != entries_.end();
}

Result<Tensor> SafetensorsFile::read(std::string_view name) const {
  const std::string src = path_.string();
  const auto it = entries_.find(name);
  if (it == entries_.end())
    return fail(ErrorCode::kNotFound,
                src + ": missing tensor '" + std::string(name) + "' in the safetensors file");
  const TensorInfo& info = it->second;
  const std::string where = src + ": tensor '" + std::string(name) + "'";
  const std::size_t esize = element_size(info.dtype);
  if (info.dtype != "F32" && info.dtype != "F16" && info.dtype != "BF16" && info.dtype != "F64")
    return fail(ErrorCode::kUnsupported,
                where + ": dtype " + info.dtype + " is not a float type (F32, F16, BF16, F64)");
  std::vector<std::uint8_t> bytes(info.end - info.begin);
  std::ifstream in(path_, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(data_start_ + info.begin));
  if (!in ||
      !in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size())))
    return fail(ErrorCode::kIo, where + ": cannot read its bytes (file changed since opened?)");
  Tensor t;
  t.shape = info.shape;
  const std::size_t n = bytes.size() / esize;
  t.data.resize(n);
  const std::uint8_t* p = bytes.data();
  if (info.dtype == "F32") {
    std::memcpy(t.data.data(), p, n * 4);
  } else if (info.dtype == "F64") {
    for (std::size_t i = 0; i < n; ++i) {
      double v;
      std::memcpy(&v, p + 8 * i, 8);
      t.data[i] = static_cast<float>(v);
    }
  } else {
    const bool half = info.dtype == "F16";
    for (std::size_t i = 0; i < n; ++i) {
      std::uint16_t v;
      std::memcpy(&v, p + 2 * i, 2);
      t.data[i] = half ? half_to_float(v) : bf16_to_float(v);
    }
  }
  return t;
}

Result<Tensor> SafetensorsFile::read(std::string_view name,
                                     std::span<const std::int64_t> shape) const {
  const auto it = entries_.find(name);
  if (it != entries_.end() &&
      !std::equal(it->second.shape.begin(), it->second.shape.end(), shape.begin(), shape.end()))
    return fail(ErrorCode::kInconsistent, path_.string() + ": tensor '" + std::string(name) +
                                              "' has shape " + shape_string(it->second.shape) +
                                              ", expected " + shape_string(shape));
  return read(name);
}

Result<void> write_safetensors(const std::filesystem::path& path,
                               const std::map<std::string, Tensor>& tensors, TensorDtype dtype,
                               const Json& metadata) {
  const std::size_t esize = dtype == TensorDtype::kF64 ? 8 : dtype == TensorDtype::kF32 ? 4 : 2;
  Json header = Json::object();
  if (!metadata.empty()) header["__metadata__"] = metadata;
  std::uint64_t offset = 0;
  for (const auto& [name, t] : tensors) {
    if (static_cast<std::size_t>(t.numel()) != t.data.size())
      return fail(ErrorCode::kInvalidArgument, path.string() + ": tensor '" + name + "' has " +
                                                   std::to_string(t.data.size()) +
                                                   " values for shape " + shape_string(t.shape));
    const std::uint64_t bytes = t.data.size() * esize;
    header[name] = {{"dtype", std::string(to_string(dtype))},
                    {"shape", t.shape},
                    {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
  }
  std::string text = header.dump();
  text.append((8 - text.size() % 8) % 8, ' ');
  std::vector<std::uint8_t> out(8 + text.size() + offset);
  const std::uint64_t len = text.size();
  std::memcpy(out.data(), &len, 8);
  std::memcpy(out.data() + 8, text.data(), text.size());
  std::uint8_t* p = out.data() + 8 + text.size();
  for (const auto& [name, t] : tensors) {
    for (const float v : t.data) {
      if (dtype == TensorDtype::kF32) {
        std::memcpy(p, &v, 4);
      } else if (dtype == TensorDtype::kF64) {
        const double d = v;
        std::memcpy(p, &d, 8);
      } else {
        const std::uint16_t h = dtype == TensorDtype::kF16 ? float_to_half(v) : float_to_bf16(v);
        std::memcpy(p, &h, 2);
      }
      p += esize;
    }
  }
  return write_file_atomic(path, std::span<const std::uint8_t>(out));
}

}  // namespace mvgsr::features
