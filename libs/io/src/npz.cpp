#include "mvgsr/io/npz.h"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>

#include "mvgsr/core/fs.h"

namespace mvgsr {

static_assert(std::endian::native == std::endian::little, "npz IO assumes a little-endian host");

namespace {

template <typename T>
T load_le(const std::uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

// Parses "'key': value" pairs of the numpy header dict, enough for descr/fortran_order/shape.
Result<void> parse_header(std::string_view h, std::string& descr, bool& fortran,
                          std::vector<std::size_t>& shape, const std::string& src) {
  const auto find_value = [&](std::string_view key) -> std::string_view {
    auto pos = h.find(key);
    if (pos == std::string_view::npos || pos == 0 || h[pos - 1] != '\'') return {};
    pos = h.find(':', pos + key.size());
    if (pos == std::string_view::npos) return {};
    return h.substr(pos + 1);
  };
  auto d = find_value("descr");
  const auto q1 = d.find('\'');
  const auto q2 = q1 == std::string_view::npos ? q1 : d.find('\'', q1 + 1);
  if (q2 == std::string_view::npos)
    return fail(ErrorCode::kParse, src + ": npy header has no descr");
  descr = std::string(d.substr(q1 + 1, q2 - q1 - 1));
  auto f = find_value("fortran_order");
  while (!f.empty() && f.front() == ' ') f.remove_prefix(1);
  fortran = f.starts_with("True");
  auto s = find_value("shape");
  const auto p1 = s.find('(');
  const auto p2 = s.find(')');
  if (p1 == std::string_view::npos || p2 == std::string_view::npos || p2 < p1)
    return fail(ErrorCode::kParse, src + ": npy header has no shape");
  auto dims = s.substr(p1 + 1, p2 - p1 - 1);
  shape.clear();
  while (!dims.empty()) {
    while (!dims.empty() && (dims.front() == ' ' || dims.front() == ',')) dims.remove_prefix(1);
    if (dims.empty()) break;
    std::size_t v = 0;
    const auto [ptr, ec] = std::from_chars(dims.data(), dims.data() + dims.size(), v);
    if (ec != std::errc()) return fail(ErrorCode::kParse, src + ": bad npy shape");
    dims.remove_prefix(static_cast<std::size_t>(ptr - dims.data()));
    shape.push_back(v);
  }
  return ok();
}

}  // namespace

Result<NpyArray> parse_npy(std::span<const std::uint8_t> b, std::string_view source) {
  const std::string src(source);
  if (b.size() < 10 || std::memcmp(b.data(), "\x93NUMPY", 6) != 0)
    return fail(ErrorCode::kParse, src + ": not an npy array (bad magic)");
  const int major = b[6];
  std::size_t header_len = 0, offset = 0;
  if (major == 1) {
    header_len = load_le<std::uint16_t>(b.data() + 8);
    offset = 10;
  } else if (major == 2 || major == 3) {
    if (b.size() < 12) return fail(ErrorCode::kParse, src + ": truncated npy header");
    header_len = load_le<std::uint32_t>(b.data() + 8);
    offset = 12;
  } else {
    return fail(ErrorCode::kUnsupported,
                src + ": npy version " + std::to_string(major) + " not supported");
  }
  if (offset + header_len > b.size())
    return fail(ErrorCode::kParse, src + ": truncated npy header");
  const std::string_view header(reinterpret_cast<const char*>(b.data() + offset), header_len);
  NpyArray arr;
  bool fortran = false;
  MVGSR_TRY_VOID(parse_header(header, arr.dtype, fortran, arr.shape, src));
  // Element and byte counts checked against the data present before anything is sized by them
  // (a corrupt shape would otherwise overflow them).
  const std::size_t available = b.size() - (offset + header_len);
  std::size_t count = 1;
  for (auto d : arr.shape) {
    if (d != 0 && count > available / d)
      return fail(ErrorCode::kParse, src + ": npy shape claims more elements than the file's " +
                                         std::to_string(available) + " data bytes");
    count *= d;
  }
  const std::string& dt = arr.dtype;
  if (dt.size() < 3 || dt[0] == '>')
    return fail(ErrorCode::kUnsupported,
                src + ": dtype " + dt + " not supported (need little-endian)");
  const char kind = dt[1];
  std::size_t width = 0;
  std::from_chars(dt.data() + 2, dt.data() + dt.size(), width);
  if (!((kind == 'f' && (width == 4 || width == 8)) ||
        ((kind == 'i' || kind == 'u') && (width == 1 || width == 2 || width == 4 || width == 8)) ||
        (kind == 'b' && width == 1)))
    return fail(ErrorCode::kUnsupported, src + ": dtype " + dt + " not supported");
  const std::uint8_t* p = b.data() + offset + header_len;
  if (width != 0 && count > available / width)
    return fail(ErrorCode::kParse, src + ": truncated npy data: " + std::to_string(count) +
                                       " elements of " + std::to_string(width) + " bytes, have " +
                                       std::to_string(available) + " bytes");
  const std::size_t need = count * width;
  if (static_cast<std::size_t>(b.data() + b.size() - p) < need)
    return fail(ErrorCode::kParse, src + ": truncated npy data: expected " + std::to_string(need) +
                                       " bytes, have " + std::to_string(b.data() + b.size() - p));
  std::vector<double> raw(count);
  for (std::size_t i = 0; i < count; ++i) {
    const std::uint8_t* q = p + i * width;
    double v = 0;
    if (kind == 'f')
      v = width == 4 ? load_le<float>(q) : load_le<double>(q);
    else if (kind == 'u' || kind == 'b')
      v = width == 1   ? q[0]
          : width == 2 ? load_le<std::uint16_t>(q)
          : width == 4 ? load_le<std::uint32_t>(q)
                       : static_cast<double>(load_le<std::uint64_t>(q));
    else
      v = width == 1   ? static_cast<std::int8_t>(q[0])
          : width == 2 ? load_le<std::int16_t>(q)
          : width == 4 ? load_le<std::int32_t>(q)
                       : static_cast<double>(load_le<std::int64_t>(q));
    raw[i] = v;
  }
  if (fortran && arr.shape.size() > 1) {
    // Column-major to row-major: element with C index (i0..in) sits at F offset sum(i_k *
    // stride_k).
    arr.data.resize(count);
    const std::size_t nd = arr.shape.size();
    std::vector<std::size_t> idx(nd, 0);
    for (std::size_t c = 0; c < count; ++c) {
      std::size_t f = 0, stride = 1;
      for (std::size_t k = 0; k < nd; ++k) {
        f += idx[k] * stride;
        stride *= arr.shape[k];
      }
      arr.data[c] = raw[f];
      for (std::size_t k = nd; k-- > 0;) {
        if (++idx[k] < arr.shape[k]) break;
        idx[k] = 0;
      }
    }
  } else {
    arr.data = std::move(raw);
  }
  return arr;
}

Result<NpyArray> read_npy(const std::filesystem::path& path) {
  const auto bytes = MVGSR_TRY(read_file_bytes(path));
  return parse_npy(bytes, path.string());
}

Result<std::map<std::string, NpyArray>> read_npz(const std::filesystem::path& path) {
  const auto bytes = MVGSR_TRY(read_file_bytes(path));
  const std::string src = path.string();
  const std::uint8_t* b = bytes.data();
  const std::size_t n = bytes.size();
  // [off, off + len) lies in the file; in subtractions, as both come from it and may wrap.
  const auto fits = [n](std::uint64_t off, std::uint64_t len) {
    return off <= n && len <= n - off;
  };
  // End of central directory: last occurrence of PK\5\6 in the final 64 KiB + 22 bytes.
  std::size_t eocd = std::string::npos;
  const std::size_t lowest = n > 65557 ? n - 65557 : 0;
  for (std::size_t i = n >= 22 ? n - 21 : 0; i-- > lowest;) {
    if (load_le<std::uint32_t>(b + i) == 0x06054b50) {
      eocd = i;
      break;
    }
  }
  if (eocd == std::string::npos)
    return fail(ErrorCode::kParse, src + ": not a zip/npz archive (no end of central directory)");
  std::uint64_t entries = load_le<std::uint16_t>(b + eocd + 10);
  std::uint64_t cd_offset = load_le<std::uint32_t>(b + eocd + 16);
  if ((entries == 0xFFFF || cd_offset == 0xFFFFFFFF) && eocd >= 20 &&
      load_le<std::uint32_t>(b + eocd - 20) == 0x07064b50) {
    const std::uint64_t z64 = load_le<std::uint64_t>(b + eocd - 20 + 8);
    if (!fits(z64, 56)) return fail(ErrorCode::kParse, src + ": truncated zip64 directory");
    entries = load_le<std::uint64_t>(b + z64 + 32);
    cd_offset = load_le<std::uint64_t>(b + z64 + 48);
  }
  std::map<std::string, NpyArray> out;
  std::uint64_t pos = cd_offset;
  for (std::uint64_t e = 0; e < entries; ++e) {
    if (!fits(pos, 46) || load_le<std::uint32_t>(b + pos) != 0x02014b50)
      return fail(ErrorCode::kParse, src + ": corrupt zip central directory");
    const std::uint16_t method = load_le<std::uint16_t>(b + pos + 10);
    std::uint64_t csize = load_le<std::uint32_t>(b + pos + 20);
    std::uint64_t usize = load_le<std::uint32_t>(b + pos + 24);
    const std::uint16_t name_len = load_le<std::uint16_t>(b + pos + 28);
    const std::uint16_t extra_len = load_le<std::uint16_t>(b + pos + 30);
    const std::uint16_t comment_len = load_le<std::uint16_t>(b + pos + 32);
    std::uint64_t local = load_le<std::uint32_t>(b + pos + 42);
    const std::uint32_t crc = load_le<std::uint32_t>(b + pos + 16);
    if (!fits(pos + 46, std::uint64_t{name_len} + extra_len))
      return fail(ErrorCode::kParse, src + ": corrupt zip central directory");
    std::string name(reinterpret_cast<const char*>(b + pos + 46), name_len);
    // zip64 extended information: present fields are those whose 32-bit value is 0xFFFFFFFF,
    // each read only inside its record, and the records only inside the extra field.
    const std::uint64_t extra_end = pos + 46 + name_len + extra_len;
    for (std::uint64_t x = pos + 46 + name_len; x + 4 <= extra_end;) {
      const std::uint16_t id = load_le<std::uint16_t>(b + x),
                          len = load_le<std::uint16_t>(b + x + 2);
      if (len > extra_end - x - 4)
        return fail(ErrorCode::kParse, src + ": corrupt zip extra field in entry " + name);
      if (id == 0x0001) {
        std::uint64_t f = x + 4;
        const std::uint64_t f_end = f + len;
        for (std::uint64_t* field : {&usize, &csize, &local}) {
          if (*field != 0xFFFFFFFF) continue;
          if (f_end - f < 8)
            return fail(ErrorCode::kParse, src + ": short zip64 record in entry " + name);
          *field = load_le<std::uint64_t>(b + f);
          f += 8;
        }
      }
      x += 4 + len;
    }
    pos += 46 + name_len + extra_len + comment_len;
    if (!fits(local, 30) || load_le<std::uint32_t>(b + local) != 0x04034b50)
      return fail(ErrorCode::kParse, src + ": corrupt zip entry " + name);
    const std::uint64_t data = local + 30 + load_le<std::uint16_t>(b + local + 26) +
                               load_le<std::uint16_t>(b + local + 28);
    if (!fits(data, csize)) return fail(ErrorCode::kParse, src + ": truncated zip entry " + name);
    // Sizes come from the file: refuse what zlib's 32-bit counters cannot take, and an
    // uncompressed size past deflate's largest ratio (1032:1) before allocating it.
    // A stored entry's two sizes are one.
    if (usize >= 0xFFFFFFFFu || (method == 8 && usize > 1032 * csize + 1024) ||
        (method == 0 && usize != csize))
      return fail(ErrorCode::kParse,
                  src + ": implausible size " + std::to_string(usize) + " of zip entry " + name);
    std::vector<std::uint8_t> raw;
    if (method == 0) {
      raw.assign(b + data, b + data + csize);
    } else if (method == 8) {
      raw.resize(usize);
      z_stream zs{};
      if (inflateInit2(&zs, -MAX_WBITS) != Z_OK)
        return fail(ErrorCode::kInternal, src + ": zlib init failed");
      zs.next_in = const_cast<Bytef*>(b + data);
      zs.avail_in = static_cast<uInt>(csize);
      zs.next_out = raw.data();
      zs.avail_out = static_cast<uInt>(usize);
      const int rc = inflate(&zs, Z_FINISH);
      inflateEnd(&zs);
      if (rc != Z_STREAM_END || zs.total_out != usize)
        return fail(ErrorCode::kParse, src + ": corrupt deflate data in entry " + name);
    } else {
      return fail(ErrorCode::kUnsupported,
                  src + ": zip compression method " + std::to_string(method) + " in entry " + name);
    }
    if (crc32(0L, raw.data(), static_cast<uInt>(raw.size())) != crc)
      return fail(ErrorCode::kParse, src + ": CRC mismatch in zip entry " + name);
    if (name.ends_with(".npy")) name.resize(name.size() - 4);
    out[name] = MVGSR_TRY(parse_npy(raw, src + ":" + name));
  }
  return out;
}

std::vector<std::uint8_t> encode_npy(std::span<const double> data,
                                     std::span<const std::size_t> shape, NpyDtype dtype) {
  std::string shape_str = "(";
  for (std::size_t i = 0; i < shape.size(); ++i)
    shape_str += std::to_string(shape[i]) + (shape.size() == 1 || i + 1 < shape.size() ? "," : "");
  shape_str += ")";
  const char* descr = dtype == NpyDtype::kFloat32   ? "<f4"
                      : dtype == NpyDtype::kFloat64 ? "<f8"
                                                    : "|u1";
  std::string header = "{'descr': '";
  header.append(descr)
      .append("', 'fortran_order': False, 'shape': ")
      .append(shape_str)
      .append(", }");
  const std::size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header += '\n';
  std::vector<std::uint8_t> out = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
  out.push_back(static_cast<std::uint8_t>(header.size() & 0xFF));
  out.push_back(static_cast<std::uint8_t>(header.size() >> 8));
  out.insert(out.end(), header.begin(), header.end());
  for (double v : data) {
    if (dtype == NpyDtype::kFloat32) {
      const float f = static_cast<float>(v);
      const auto* p = reinterpret_cast<const std::uint8_t*>(&f);
      out.insert(out.end(), p, p + 4);
    } else if (dtype == NpyDtype::kFloat64) {
      const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
      out.insert(out.end(), p, p + 8);
    } else {
      out.push_back(static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.0, 255.0))));
    }
  }
  return out;
}

std::vector<std::uint8_t> encode_npy_f32(std::span<const float> data,
                                         std::span<const std::size_t> shape) {
  std::vector<double> d(data.begin(), data.end());
  return encode_npy(d, shape, NpyDtype::kFloat32);
}

std::vector<std::uint8_t> encode_npy_image(const ImageF& image) {
  std::vector<std::size_t> shape = {static_cast<std::size_t>(image.height()),
                                    static_cast<std::size_t>(image.width())};
  if (image.channels() > 1) shape.push_back(static_cast<std::size_t>(image.channels()));
  return encode_npy_f32(image.data(), shape);
}

Result<void> write_npz(const std::filesystem::path& path, std::span<const NpzEntry> entries,
                       bool compress) {
  std::vector<std::uint8_t> out, cd;
  const auto put16 = [](std::vector<std::uint8_t>& v, std::uint32_t x) {
    v.push_back(x & 0xFF);
    v.push_back((x >> 8) & 0xFF);
  };
  const auto put32 = [&](std::vector<std::uint8_t>& v, std::uint32_t x) {
    put16(v, x & 0xFFFF);
    put16(v, x >> 16);
  };
  for (const auto& e : entries) {
    const std::string name = e.name + ".npy";
    std::vector<std::uint8_t> body;
    if (e.npy.size() >= 0xFFFFFFFFu)
      return fail(ErrorCode::kUnsupported,
                  path.string() + ": npz entries over 4 GiB are not supported");
    if (compress) {
      z_stream zs{};
      if (deflateInit2(&zs, Z_DEFAULT_COMPRESSION, Z_DEFLATED, -MAX_WBITS, 8, Z_DEFAULT_STRATEGY) !=
          Z_OK)
        return fail(ErrorCode::kInternal, path.string() + ": zlib init failed");
      body.resize(deflateBound(&zs, e.npy.size()));
      zs.next_in = const_cast<Bytef*>(e.npy.data());
      zs.avail_in = static_cast<uInt>(e.npy.size());
      zs.next_out = body.data();
      zs.avail_out = static_cast<uInt>(body.size());
      const int rc = deflate(&zs, Z_FINISH);
      body.resize(zs.total_out);
      deflateEnd(&zs);
      if (rc != Z_STREAM_END) return fail(ErrorCode::kInternal, path.string() + ": deflate failed");
    } else {
      body = e.npy;
    }
    if (body.size() >= 0xFFFFFFFFu || out.size() >= 0xFFFFFFFFu)
      return fail(ErrorCode::kUnsupported,
                  path.string() + ": npz entries over 4 GiB are not supported");
    const std::uint32_t crc =
        static_cast<std::uint32_t>(crc32(0L, e.npy.data(), static_cast<uInt>(e.npy.size())));
    const std::uint32_t local = static_cast<std::uint32_t>(out.size());
    const std::uint16_t method = compress ? 8 : 0;
    put32(out, 0x04034b50);
    put16(out, 20);
    put16(out, 0);
    put16(out, method);
    put16(out, 0);
    put16(out, 0x21);
    put32(out, crc);
    put32(out, static_cast<std::uint32_t>(body.size()));
    put32(out, static_cast<std::uint32_t>(e.npy.size()));
    put16(out, static_cast<std::uint32_t>(name.size()));
    put16(out, 0);
    out.insert(out.end(), name.begin(), name.end());
    out.insert(out.end(), body.begin(), body.end());
    put32(cd, 0x02014b50);
    put16(cd, 20);
    put16(cd, 20);
    put16(cd, 0);
    put16(cd, method);
    put16(cd, 0);
    put16(cd, 0x21);
    put32(cd, crc);
    put32(cd, static_cast<std::uint32_t>(body.size()));
    put32(cd, static_cast<std::uint32_t>(e.npy.size()));
    put16(cd, static_cast<std::uint32_t>(name.size()));
    put16(cd, 0);
    put16(cd, 0);
    put16(cd, 0);
    put16(cd, 0);
    put32(cd, 0);
    put32(cd, local);
    cd.insert(cd.end(), name.begin(), name.end());
  }
  const std::uint32_t cd_offset = static_cast<std::uint32_t>(out.size());
  out.insert(out.end(), cd.begin(), cd.end());
  put32(out, 0x06054b50);
  put16(out, 0);
  put16(out, 0);
  put16(out, static_cast<std::uint32_t>(entries.size()));
  put16(out, static_cast<std::uint32_t>(entries.size()));
  put32(out, static_cast<std::uint32_t>(cd.size()));
  put32(out, cd_offset);
  put16(out, 0);
  return write_file_atomic(path, out);
}

}  // namespace mvgsr
