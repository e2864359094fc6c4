#include "mvgsr/io/gaussian_ply.h"

#include <fmt/core.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <numeric>
#include <optional>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/log.h"
#include "mvgsr/io/ply.h"

namespace mvgsr {

namespace {

Result<void> check_gaussians(const GaussianSet& g) {
  if (g.sh_degree < 0 || g.sh_degree > 3)
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("SH degree {} is not in 0..3", g.sh_degree));
  const std::size_t n = g.size();
  const auto k = static_cast<std::size_t>(g.coeffs());
  if (g.means.size() != 3 * n || g.log_scales.size() != 3 * n || g.quats.size() != 4 * n ||
      g.sh.size() != 3 * k * n) {
    return fail(
        ErrorCode::kInvalidArgument,
        fmt::format(
            "inconsistent Gaussian arrays for {} Gaussians of degree {}: means {}, log_scales {}, "
            "quats {}, sh {} values",
            n, g.sh_degree, g.means.size(), g.log_scales.size(), g.quats.size(), g.sh.size()));
  }
  return ok();
}

/// What a known 3DGS vertex property holds; normals are recognised but not stored.
enum class Field { kMean, kNormal, kDc, kRest, kOpacity, kScale, kRot };

struct KnownProperty {
  Field field;
  int index;  // component / coefficient index within the field
};

std::optional<KnownProperty> classify(std::string_view name) {
  auto indexed = [&](std::string_view prefix, int limit) -> std::optional<int> {
    if (!name.starts_with(prefix)) return std::nullopt;
    const std::string_view digits = name.substr(prefix.size());
    int v = -1;
    const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), v);
    if (digits.empty() || r.ec != std::errc() || r.ptr != digits.data() + digits.size() || v < 0 ||
        v >= limit)
      return std::nullopt;
    if (digits.size() > 1 && digits.front() == '0') return std::nullopt;  // "f_rest_01" is not ours
    return v;
  };
  if (name == "x") return KnownProperty{Field::kMean, 0};
  if (name == "y") return KnownProperty{Field::kMean, 1};
  if (name == "z") return KnownProperty{Field::kMean, 2};
  if (name == "nx") return KnownProperty{Field::kNormal, 0};
  if (name == "ny") return KnownProperty{Field::kNormal, 1};
  if (name == "nz") return KnownProperty{Field::kNormal, 2};
  if (name == "opacity") return KnownProperty{Field::kOpacity, 0};
  if (auto i = indexed("f_dc_", 3)) return KnownProperty{Field::kDc, *i};
  if (auto i = indexed("f_rest_", 1 << 20)) return KnownProperty{Field::kRest, *i};
  if (auto i = indexed("scale_", 3)) return KnownProperty{Field::kScale, *i};
  if (auto i = indexed("rot_", 4)) return KnownProperty{Field::kRot, *i};
  return std::nullopt;
}

int degree_for_rest_count(std::size_t m) {
  for (int d = 0; d <= 3; ++d)
    if (static_cast<std::size_t>(3 * (sh_coeff_count(d) - 1)) == m) return d;
  return -1;
}

float sigmoid(float x) {
  return 1.0f / (1.0f + std::exp(-x));
}

std::uint8_t quantise_unit(float v) {
  // numpy: (v * 255).clip(0, 255).astype(uint8) — clip, then truncate toward zero.
  const float s = std::clamp(v * 255.0f, 0.0f, 255.0f);
  return static_cast<std::uint8_t>(std::isnan(s) ? 0.0f : s);
}

}  // namespace

std::vector<std::string> gaussian_ply_property_names(int sh_degree) {
  MVGSR_CHECK(sh_degree >= 0 && sh_degree <= 3, "SH degree out of range");
  std::vector<std::string> names = {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"};
  const int rest = 3 * (sh_coeff_count(sh_degree) - 1);
  for (int i = 0; i < rest; ++i) names.push_back("f_rest_" + std::to_string(i));
  names.emplace_back("opacity");
  for (int i = 0; i < 3; ++i) names.push_back("scale_" + std::to_string(i));
  for (int i = 0; i < 4; ++i) names.push_back("rot_" + std::to_string(i));
  return names;
}

Result<std::vector<std::uint8_t>> encode_gaussian_ply(const GaussianSet& g) {
  MVGSR_TRY_VOID(check_gaussians(g));
  const std::size_t n = g.size();
  const auto k = static_cast<std::size_t>(g.coeffs());
  ply::Header header;
  header.format = ply::Format::kBinaryLittleEndian;
  ply::Element vertex{.name = "vertex", .count = n, .properties = {}};
  for (auto& name : gaussian_ply_property_names(g.sh_degree))
    vertex.properties.push_back(
        ply::Property{.name = std::move(name), .type = ply::Type::kFloat32});
  header.elements.push_back(std::move(vertex));
  const std::string text = ply::format_header(header);

  const std::size_t per_row = 14 + 3 * k;
  std::vector<std::uint8_t> out;
  out.reserve(text.size() + n * per_row * sizeof(float));
  out.insert(out.end(), text.begin(), text.end());
  for (std::size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) ply::append_le(out, g.means[3 * i + c]);
    for (int c = 0; c < 3; ++c) ply::append_le(out, 0.0f);  // nx ny nz
    for (std::size_t c = 0; c < 3; ++c) ply::append_le(out, g.sh[(i * k) * 3 + c]);
    for (std::size_t c = 0; c < 3; ++c)  // channel-major rest coefficients
      for (std::size_t j = 1; j < k; ++j) ply::append_le(out, g.sh[(i * k + j) * 3 + c]);
    ply::append_le(out, g.opacity_logits[i]);
    for (int c = 0; c < 3; ++c) ply::append_le(out, g.log_scales[3 * i + c]);
    for (int c = 0; c < 4; ++c) ply::append_le(out, g.quats[4 * i + c]);
  }
  return out;
}

Result<void> write_gaussian_ply(const std::filesystem::path& path, const GaussianSet& gaussians) {
  const auto bytes = MVGSR_TRY_CTX(encode_gaussian_ply(gaussians), "writing " + path.string());
  return write_file_atomic(path, bytes);
}

Result<GaussianSet> read_gaussian_ply(const std::filesystem::path& path,
                                      const GaussianPlyReadOptions& options) {
  auto bytes = MVGSR_TRY(read_file_bytes(path));
  return decode_gaussian_ply(std::move(bytes), path.string(), options);
}

Result<GaussianSet> decode_gaussian_ply(std::vector<std::uint8_t> bytes, std::string source,
                                        const GaussianPlyReadOptions& options) {
  // Check the header before decoding so schema errors come first and cost nothing.
  const auto parsed = MVGSR_TRY(ply::parse_header(bytes, source));
  const auto vi = parsed.header.find("vertex");
  auto error = [&](const std::string& what) {
    return fail(ErrorCode::kParse, source + ": " + what);
  };
  if (!vi) return error("no 'vertex' element (not a Gaussian splat PLY)");
  const ply::Element& vertex = parsed.header.elements[*vi];
  if (vertex.find("packed_position"))
    return fail(
        ErrorCode::kUnsupported,
        source +
            ": compressed splat PLY (packed_position, as SuperSplat writes) is not supported; "
            "decompress it to the standard 3DGS PLY first");

  // Classify every property; unknown ones are ignored.
  std::vector<std::optional<KnownProperty>> known(vertex.properties.size());
  std::vector<std::string> unknown;
  std::vector<std::size_t> rest_props;
  std::vector<std::string> seen;
  for (std::size_t p = 0; p < vertex.properties.size(); ++p) {
    const ply::Property& prop = vertex.properties[p];
    known[p] = classify(prop.name);
    if (!known[p]) {
      unknown.push_back(prop.name);
      continue;
    }
    if (std::find(seen.begin(), seen.end(), prop.name) != seen.end())
      return error(fmt::format("property '{}' appears twice", prop.name));
    seen.push_back(prop.name);
    if (prop.is_list)
      return error(fmt::format("property '{}' is a list, expected float", prop.name));
    if (!ply::is_float(prop.type))
      return error(fmt::format("property '{}' has type {}, expected float", prop.name,
                               ply::type_name(prop.type)));
    if (known[p]->field == Field::kRest) rest_props.push_back(p);
  }
  const int degree = degree_for_rest_count(rest_props.size());
  if (degree < 0)
    return error(fmt::format("{} f_rest properties; a 3DGS PLY has 0, 9, 24 or 45 (SH degree 0..3)",
                             rest_props.size()));
  {
    std::vector<bool> have(rest_props.size(), false);
    for (std::size_t p : rest_props) {
      const auto idx = static_cast<std::size_t>(known[p]->index);
      if (idx >= have.size())
        return error(fmt::format(
            "f_rest indices are not contiguous: found {} with only {} f_rest properties",
            vertex.properties[p].name, rest_props.size()));
      have[idx] = true;
    }
  }
  const std::vector<std::string> standard = gaussian_ply_property_names(degree);
  for (const auto& name : standard) {
    if (name == "nx" || name == "ny" || name == "nz") continue;  // optional: we do not use normals
    if (std::find(seen.begin(), seen.end(), name) == seen.end())
      return error(fmt::format("missing property '{}'", name));
  }
  if (options.strict_order) {
    std::size_t next = 0;
    for (std::size_t p = 0; p < vertex.properties.size(); ++p) {
      if (!known[p]) continue;
      if (next >= standard.size() || vertex.properties[p].name != standard[next])
        return error(fmt::format("property {} is {}, expected {} (standard 3DGS order required)", p,
                                 vertex.properties[p].name,
                                 next < standard.size() ? standard[next] : "nothing"));
      ++next;
    }
    if (next < standard.size()) return error(fmt::format("missing property '{}'", standard[next]));
  }
  if (!unknown.empty()) {
    std::string list;
    for (const auto& u : unknown) list += (list.empty() ? "" : ", ") + u;
    log::info("{}: ignoring {} unknown vertex properties: {}", source, unknown.size(), list);
  }
  for (std::size_t e = 0; e < parsed.header.elements.size(); ++e)
    if (e != *vi) log::info("{}: ignoring element '{}'", source, parsed.header.elements[e].name);

  const ply::PlyFile file = MVGSR_TRY(ply::PlyFile::parse(std::move(bytes), source));
  GaussianSet g;
  g.sh_degree = degree;
  const std::size_t n = vertex.count;
  g.resize(n);
  const auto k = static_cast<std::size_t>(g.coeffs());
  // Destination of each property: a pointer to the i = 0 slot and the per-Gaussian stride.
  struct Target {
    std::size_t prop;
    float* base;
    std::size_t stride;
  };
  std::vector<Target> targets;
  for (std::size_t p = 0; p < vertex.properties.size(); ++p) {
    if (!known[p]) continue;
    const auto idx = static_cast<std::size_t>(known[p]->index);
    switch (known[p]->field) {
      case Field::kMean:
        targets.push_back({p, g.means.data() + idx, 3});
        break;
      case Field::kNormal:
        break;
      case Field::kDc:
        targets.push_back({p, g.sh.data() + idx, 3 * k});
        break;
      case Field::kRest: {
        // f_rest_{c(K-1) + j-1} holds coefficient j of channel c.
        const std::size_t c = idx / (k - 1);
        const std::size_t j = idx % (k - 1) + 1;
        targets.push_back({p, g.sh.data() + j * 3 + c, 3 * k});
        break;
      }
      case Field::kOpacity:
        targets.push_back({p, g.opacity_logits.data(), 1});
        break;
      case Field::kScale:
        targets.push_back({p, g.log_scales.data() + idx, 3});
        break;
      case Field::kRot:
        targets.push_back({p, g.quats.data() + idx, 4});
        break;
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    for (const Target& t : targets) {
      const float v = file.get<float>(*vi, i, t.prop);
      if (!std::isfinite(v))
        return error(fmt::format("vertex {}: {} is {} (NaN or infinite values are not accepted)", i,
                                 vertex.properties[t.prop].name, v));
      t.base[i * t.stride] = v;
    }
  }
  return g;
}

std::vector<std::size_t> splat_order(const GaussianSet& g) {
  const std::size_t n = g.size();
  std::vector<double> importance(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double s = static_cast<double>(g.log_scales[3 * i]) + g.log_scales[3 * i + 1] +
                     g.log_scales[3 * i + 2];
    importance[i] = std::exp(s) / (1.0 + std::exp(-static_cast<double>(g.opacity_logits[i])));
  }
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return importance[a] > importance[b]; });
  return order;
}

Result<void> write_splat(const std::filesystem::path& path, const GaussianSet& g) {
  MVGSR_TRY_VOID_CTX(check_gaussians(g), "writing " + path.string());
  const auto k = static_cast<std::size_t>(g.coeffs());
  std::vector<std::uint8_t> out;
  out.reserve(g.size() * kSplatRecordBytes);
  for (const std::size_t i : splat_order(g)) {
    for (int c = 0; c < 3; ++c) ply::append_le(out, g.means[3 * i + c]);
    for (int c = 0; c < 3; ++c) ply::append_le(out, std::exp(g.log_scales[3 * i + c]));
    for (std::size_t c = 0; c < 3; ++c)
      out.push_back(quantise_unit(0.5f + kShC0 * g.sh[i * k * 3 + c]));
    out.push_back(quantise_unit(sigmoid(g.opacity_logits[i])));
    const float* q = &g.quats[4 * i];
    const float norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int c = 0; c < 4; ++c) {
      const float unit = norm > 0.0f && std::isfinite(norm) ? q[c] / norm : (c == 0 ? 1.0f : 0.0f);
      const float s = std::clamp(unit * 128.0f + 128.0f, 0.0f, 255.0f);
      out.push_back(static_cast<std::uint8_t>(std::isnan(s) ? 128.0f : s));
    }
  }
  return write_file_atomic(path, out);
}

Result<GaussianSet> read_splat(const std::filesystem::path& path) {
  const auto bytes = MVGSR_TRY(read_file_bytes(path));
  if (bytes.size() % kSplatRecordBytes != 0)
    return fail(
        ErrorCode::kParse,
        fmt::format("{}: size {} bytes is not a multiple of {} (not a .splat file or truncated)",
                    path.string(), bytes.size(), kSplatRecordBytes));
  const std::size_t n = bytes.size() / kSplatRecordBytes;
  GaussianSet g;
  g.sh_degree = 0;
  g.resize(n);
  auto load_f32 = [&](std::size_t at) {
    std::uint8_t b[4];
    std::memcpy(b, bytes.data() + at, 4);
    if constexpr (std::endian::native == std::endian::big) std::reverse(b, b + 4);
    float v;
    std::memcpy(&v, b, 4);
    return v;
  };
  auto mid = [](std::uint8_t q) { return (static_cast<float>(q) + 0.5f) / 255.0f; };
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t at = i * kSplatRecordBytes;
    for (int c = 0; c < 3; ++c) {
      const float x = load_f32(at + 4 * c), s = load_f32(at + 12 + 4 * c);
      // As the PLY reader: a non-finite position or a scale that is not positive and finite
      // would reach every renderer as NaN or −∞.
      if (!std::isfinite(x) || !(s > 0.0f && std::isfinite(s)))
        return fail(ErrorCode::kParse, fmt::format("{}: splat {}: {} {} is {}", path.string(), i,
                                                   std::isfinite(x) ? "scale" : "position",
                                                   "xyz"[c], std::isfinite(x) ? s : x));
      g.means[3 * i + c] = x;
      g.log_scales[3 * i + c] = std::log(s);
    }
    for (int c = 0; c < 3; ++c) g.sh[3 * i + c] = (mid(bytes[at + 24 + c]) - 0.5f) / kShC0;
    const float alpha = std::min(mid(bytes[at + 27]), 1.0f - 0.25f / 255.0f);
    g.opacity_logits[i] = std::log(alpha / (1.0f - alpha));
    for (int c = 0; c < 4; ++c)
      g.quats[4 * i + c] = (static_cast<float>(bytes[at + 28 + c]) + 0.5f - 128.0f) / 128.0f;
  }
  return g;
}

}  // namespace mvgsr
