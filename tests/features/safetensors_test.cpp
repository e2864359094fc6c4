#include "mvgsr/features/safetensors.h"

#include <doctest/doctest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <random>
#include <string>

#include "mvgsr/core/fs.h"
#include "test_util.h"

using namespace mvgsr;
using namespace mvgsr::features;

namespace {

Tensor random_tensor(std::vector<std::int64_t> shape, std::uint32_t seed, float scale = 1) {
  Tensor t;
  t.shape = std::move(shape);
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0, scale);
  t.data.resize(static_cast<std::size_t>(t.numel()));
  for (float& v : t.data) v = n(rng);
  return t;
}

/// A safetensors file from a literal header and raw data bytes, for malformed cases.
void write_raw(const std::filesystem::path& path, const std::string& header, std::size_t data_bytes,
               std::uint64_t declared_len = 0) {
  std::ofstream out(path, std::ios::binary);
  const std::uint64_t len = declared_len != 0 ? declared_len : header.size();
  out.write(reinterpret_cast<const char*>(&len), 8);
  out << header;
  const std::string zeros(data_bytes, '\0');
  out << zeros;
}

bool mentions(const Error& e, const std::string& s) {
  return e.what().find(s) != std::string::npos;
}

}  // namespace

TEST_CASE("features/safetensors: F32/F64 round trip exactly, F16/BF16 within their rounding") {
  test::ScratchDir dir("safetensors_roundtrip");
  std::map<std::string, Tensor> tensors;
  tensors["a.weight"] = random_tensor({3, 4, 5}, 1);
  tensors["b"] = random_tensor({7}, 2, 100);
  tensors["scalar"] = Tensor{{}, {3.25f}};
  tensors["empty"] = Tensor{{0, 4}, {}};
  const Json meta = {{"format", "pt"}, {"note", "test"}};
  for (const auto dtype :
       {TensorDtype::kF32, TensorDtype::kF64, TensorDtype::kF16, TensorDtype::kBF16}) {
    CAPTURE(to_string(dtype));
    const auto path = dir / (std::string(to_string(dtype)) + ".safetensors");
    REQUIRE(write_safetensors(path, tensors, dtype, meta));
    // The data section starts 8-byte aligned, as the reference writer pads it.
    std::uint64_t header_len = 0;
    std::ifstream(path, std::ios::binary).read(reinterpret_cast<char*>(&header_len), 8);
    CHECK(header_len % 8 == 0);
    auto file = SafetensorsFile::open(path);
    REQUIRE(file);
    CHECK(file->entries().size() == tensors.size());
    CHECK(file->metadata() == meta);
    CHECK(file->entries().at("a.weight").dtype == to_string(dtype));
    for (const auto& [name, t] : tensors) {
      CAPTURE(name);
      const auto r = file->read(name, t.shape);
      REQUIRE(r);
      CHECK(r->shape == t.shape);
      REQUIRE(r->data.size() == t.data.size());
      // Relative rounding of the format: exact, 2^-11 (half), 2^-8 (bfloat16).
      const double tol = dtype == TensorDtype::kF16    ? std::ldexp(1.0, -11)
                         : dtype == TensorDtype::kBF16 ? std::ldexp(1.0, -8)
                                                       : 0.0;
      for (std::size_t i = 0; i < t.data.size(); ++i)
        REQUIRE(std::abs(r->data[i] - t.data[i]) <= tol * std::abs(t.data[i]) + 1e-30);
    }
  }
}

TEST_CASE("features/safetensors: half and bfloat16 conversions") {
  // Every finite half survives half -> float -> half.
  for (std::uint32_t h = 0; h < 0x10000; ++h) {
    if ((h & 0x7c00u) == 0x7c00u && (h & 0x3ffu) != 0) continue;  // NaN payloads
    REQUIRE(float_to_half(half_to_float(static_cast<std::uint16_t>(h))) == h);
  }
  CHECK(float_to_half(1.0f) == 0x3c00);
  CHECK(float_to_half(-2.0f) == 0xc000);
  CHECK(float_to_half(65504.0f) == 0x7bff);
  CHECK(float_to_half(65520.0f) == 0x7c00);                      // rounds to +Inf
  CHECK(float_to_half(0.1f) == 0x2e66);                          // 0.0999755859375
  CHECK(float_to_half(std::ldexp(1.0f, -24)) == 1);              // smallest subnormal
  CHECK(float_to_half(std::ldexp(1.0f, -26)) == 0);              // below half of it
  CHECK(float_to_half(1.0f + std::ldexp(1.0f, -11)) == 0x3c00);  // tie to even
  CHECK(float_to_half(1.0f + 3 * std::ldexp(1.0f, -11)) == 0x3c02);
  CHECK(std::isnan(half_to_float(float_to_half(std::nanf("")))));
  CHECK(half_to_float(0x3555) == doctest::Approx(0.333251953125).epsilon(1e-12));
  CHECK(float_to_bf16(1.0f) == 0x3f80);
  CHECK(bf16_to_float(0x4049) == 3.140625f);
  CHECK(float_to_bf16(std::bit_cast<float>(0x3f808000u)) == 0x3f80);  // tie to even (down)
  CHECK(float_to_bf16(std::bit_cast<float>(0x3f818000u)) == 0x3f82);  // tie to even (up)
  CHECK(std::isnan(bf16_to_float(float_to_bf16(std::nanf("")))));
}

TEST_CASE("features/safetensors: errors name the file (and the tensor)") {
  test::ScratchDir dir("safetensors_errors");
  std::map<std::string, Tensor> tensors;
  tensors["w"] = random_tensor({16, 8}, 3);
  tensors["b"] = random_tensor({16}, 4);
  const auto good = dir / "good.safetensors";
  REQUIRE(write_safetensors(good, tensors));

  SUBCASE("missing file") {
    const auto r = SafetensorsFile::open(dir / "nope.safetensors");
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kNotFound);
    CHECK(mentions(r.error(), "nope.safetensors"));
  }
  SUBCASE("truncated data") {
    auto bytes = read_file_bytes(good);
    REQUIRE(bytes);
    bytes->resize(bytes->size() - 10);
    const auto cut = dir / "cut.safetensors";
    REQUIRE(write_file_atomic(cut, std::span<const std::uint8_t>(*bytes)));
    const auto r = SafetensorsFile::open(cut);
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kParse);
    CHECK(mentions(r.error(), "cut.safetensors"));
    CHECK(mentions(r.error(), "truncated"));
  }
  SUBCASE("truncated header / too short / bad JSON") {
    const auto a = dir / "short.safetensors";
    std::ofstream(a, std::ios::binary) << "abc";
    auto r = SafetensorsFile::open(a);
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kParse);
    CHECK(mentions(r.error(), "short.safetensors"));
    const auto b = dir / "header.safetensors";
    write_raw(b, "{\"w\": {}}", 0, 1000);
    r = SafetensorsFile::open(b);
    REQUIRE(!r);
    CHECK(mentions(r.error(), "header.safetensors"));
    CHECK(mentions(r.error(), "truncated"));
    const auto c = dir / "json.safetensors";
    write_raw(c, "{\"w\": [1, 2", 0);
    r = SafetensorsFile::open(c);
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kParse);
    CHECK(mentions(r.error(), "json.safetensors"));
  }
  SUBCASE("byte count that disagrees with the shape") {
    const auto p = dir / "count.safetensors";
    write_raw(p, R"({"w": {"dtype": "F32", "shape": [2, 3], "data_offsets": [0, 20]}})", 20);
    const auto r = SafetensorsFile::open(p);
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kParse);
    CHECK(mentions(r.error(), "count.safetensors"));
    CHECK(mentions(r.error(), "'w'"));
  }
  SUBCASE("a shape whose byte count wraps in 64 bits") {
    // 2^62 F32 elements are 2^64 bytes: 0 in 64 bits, which once matched offsets [0, 0].
    const auto p = dir / "wrap.safetensors";
    write_raw(
        p, R"({"w": {"dtype": "F32", "shape": [4611686018427387904], "data_offsets": [0, 0]}})", 0);
    auto r = SafetensorsFile::open(p);
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kParse);
    CHECK(mentions(r.error(), "wrap.safetensors"));
    CHECK(mentions(r.error(), "overflows 64 bits"));
    // A dimension past INT64_MAX (it became negative through get<int64_t>).
    const auto q = dir / "big.safetensors";
    write_raw(
        q, R"({"w": {"dtype": "U8", "shape": [9223372036854775809, 0], "data_offsets": [0, 0]}})",
        0);
    r = SafetensorsFile::open(q);
    REQUIRE(!r);
    CHECK(mentions(r.error(), "overflows 64 bits"));
  }
  SUBCASE("missing tensor") {
    const auto f = SafetensorsFile::open(good);
    REQUIRE(f);
    const auto r = f->read("encoder.layer.0.norm1.weight");
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kNotFound);
    CHECK(mentions(r.error(), "good.safetensors"));
    CHECK(mentions(r.error(), "encoder.layer.0.norm1.weight"));
  }
  SUBCASE("wrong shape") {
    const auto f = SafetensorsFile::open(good);
    REQUIRE(f);
    const std::vector<std::int64_t> want = {8, 16};
    const auto r = f->read("w", want);
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kInconsistent);
    CHECK(mentions(r.error(), "good.safetensors"));
    CHECK(mentions(r.error(), "(16, 8)"));
    CHECK(mentions(r.error(), "(8, 16)"));
  }
  SUBCASE("non-float dtype is listed but cannot be read; unknown dtype is a parse error") {
    const auto p = dir / "int.safetensors";
    write_raw(p,
              R"({"ids": {"dtype": "I64", "shape": [3], "data_offsets": [0, 24]},)"
              R"( "x": {"dtype": "F32", "shape": [2], "data_offsets": [24, 32]}})",
              32);
    const auto f = SafetensorsFile::open(p);
    REQUIRE(f);
    const auto x = f->read("x");
    REQUIRE(x);
    CHECK(x->data == std::vector<float>{0.0f, 0.0f});
    const auto r = f->read("ids");
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kUnsupported);
    CHECK(mentions(r.error(), "int.safetensors"));
    CHECK(mentions(r.error(), "I64"));
    const auto q = dir / "weird.safetensors";
    write_raw(q, R"({"x": {"dtype": "Q4", "shape": [2], "data_offsets": [0, 2]}})", 2);
    const auto e = SafetensorsFile::open(q);
    REQUIRE(!e);
    CHECK(e.error().code() == ErrorCode::kParse);
    CHECK(mentions(e.error(), "weird.safetensors"));
  }
}
