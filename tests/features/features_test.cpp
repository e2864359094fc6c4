#include "mvgsr/features/features.h"

#include <doctest/doctest.h>

#include <random>

#include "mvgsr/features/feature_io.h"
#include "test_util.h"

using namespace mvgsr;
using namespace mvgsr::features;

namespace {

FeatureMap random_map(int w, int h, int c, std::uint32_t seed) {
  FeatureMap m;
  m.width = w;
  m.height = h;
  m.channels = c;
  m.stride_x = 8;
  m.stride_y = 7.5;
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0, 1);
  m.data.resize(static_cast<std::size_t>(w) * h * c);
  for (std::size_t i = 0; i < m.data.size(); i += c) {
    double norm = 0;
    for (int k = 0; k < c; ++k) norm += (m.data[i + k] = n(rng)) * m.data[i + k];
    for (int k = 0; k < c; ++k) m.data[i + k] /= static_cast<float>(std::sqrt(norm));
  }
  return m;
}

}  // namespace

TEST_CASE("features/extractor: make_extractor dispatches and validates the options") {
  auto b = make_extractor({});
  REQUIRE(b);
  CHECK((*b)->name() == "builtin");
  const auto map = (*b)->extract(ImageF(64, 48, 3, 0.3f));
  REQUIRE(map);
  CHECK(map->width == 8);
  CHECK(map->height == 6);
  CHECK(!(*b)->extract(ImageF(8, 8, 1)));

  const auto unknown = make_extractor({.backend = "sift"});
  REQUIRE(!unknown);
  CHECK(unknown.error().code() == ErrorCode::kInvalidArgument);
  const auto no_weights = make_extractor({.backend = "dinov2"});
  REQUIRE(!no_weights);
  CHECK(no_weights.error().code() == ErrorCode::kInvalidArgument);
  CHECK(!make_extractor({.backend = "builtin", .long_side = -1}));
}

TEST_CASE("features/io: a feature map round-trips through .npy + .json") {
  test::ScratchDir dir("features_io");
  const FeatureMap m = random_map(9, 4, 6, 1);
  const auto path = dir / "features" / "000001.npy";
  REQUIRE(write_feature_map(path, m, "builtin"));
  CHECK(std::filesystem::exists(feature_metadata_path(path)));
  const auto r = read_feature_map(path);
  REQUIRE(r);
  CHECK(r->backend == "builtin");
  CHECK(r->map.width == 9);
  CHECK(r->map.height == 4);
  CHECK(r->map.channels == 6);
  CHECK(r->map.stride_x == 8);
  CHECK(r->map.stride_y == 7.5);
  CHECK(r->map.data == m.data);
  // A sidecar that disagrees with the array is an error naming the file.
  const FeatureMap other = random_map(3, 4, 6, 2);
  REQUIRE(write_feature_map(dir / "other.npy", other, "builtin"));
  std::filesystem::copy_file(dir / "other.json", feature_metadata_path(path),
                             std::filesystem::copy_options::overwrite_existing);
  const auto bad = read_feature_map(path);
  REQUIRE(!bad);
  CHECK(bad.error().code() == ErrorCode::kInconsistent);
  CHECK(bad.error().what().find("000001.npy") != std::string::npos);
  const auto missing = read_feature_map(dir / "absent.npy");
  REQUIRE(!missing);
  CHECK(missing.error().what().find("absent.json") != std::string::npos);
}

TEST_CASE("features/map: sample() is the cell at its centre and normalised in between") {
  const FeatureMap m = random_map(5, 4, 3, 3);
  std::vector<float> out(3);
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x) {
      REQUIRE(m.sample((x + 0.5) * m.stride_x, (y + 0.5) * m.stride_y, out.data()));
      for (int c = 0; c < 3; ++c) CHECK(out[c] == doctest::Approx(m.cell(x, y)[c]).epsilon(1e-5));
    }
  REQUIRE(m.sample(13.0, 20.0, out.data()));
  CHECK(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] == doctest::Approx(1.0).epsilon(1e-5));
  CHECK(!m.sample(1.0, 20.0, out.data()));  // left of the first cell centre
}
