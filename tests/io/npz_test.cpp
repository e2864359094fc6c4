#include "mvgsr/io/npz.h"

#include <doctest/doctest.h>

#include <fstream>

#include "mvgsr/core/fs.h"
#include "test_util.h"

using namespace mvgsr;

namespace {
bool have_numpy() {
  return test::run_command("/usr/bin/python3 -c 'import numpy' >/dev/null 2>&1") == 0;
}
}  // namespace

TEST_CASE("io/npz: our npz round-trips, stored and compressed") {
  test::ScratchDir dir("npz");
  const std::vector<double> a = {1.5, -2.25, 3.0, 1e-7, 12345.678, 0.0};
  const std::vector<std::size_t> shape = {2, 3};
  for (bool compress : {false, true}) {
    const auto path = dir / (compress ? "c.npz" : "s.npz");
    const std::vector<NpzEntry> entries = {
        {"a", encode_npy(a, shape, NpyDtype::kFloat64)},
        {"b", encode_npy(a, std::vector<std::size_t>{6}, NpyDtype::kFloat32)}};
    REQUIRE(write_npz(path, entries, compress));
    const auto r = read_npz(path);
    REQUIRE_MESSAGE(r, r.error().what());
    CHECK(r->at("a").shape == shape);
    CHECK(r->at("a").data == a);
    for (std::size_t i = 0; i < a.size(); ++i)
      CHECK(r->at("b").data[i] == static_cast<double>(static_cast<float>(a[i])));
  }
}

TEST_CASE("io/npz: reads numpy's savez and savez_compressed (zip64 extras, Fortran order)") {
  if (!have_numpy()) {
    MESSAGE("numpy not available under /usr/bin/python3; skipped");
    return;
  }
  test::ScratchDir dir("npz_numpy");
  const std::string script = dir.path().string() + "/w.py";
  std::ofstream(script) << "import numpy as np, sys\n"
                           "a = np.arange(12, dtype=np.float32).reshape(3, 4) * 0.5\n"
                           "f = np.asfortranarray(np.arange(6, dtype=np.float64).reshape(2, 3))\n"
                           "i = np.array([[1, -2], [3, 4]], dtype=np.int64)\n"
                           "np.savez(sys.argv[1] + '/s.npz', a=a, f=f, i=i)\n"
                           "np.savez_compressed(sys.argv[1] + '/c.npz', a=a, f=f, i=i)\n";
  REQUIRE(test::run_command("/usr/bin/python3 " + script + " " + dir.path().string()) == 0);
  for (const char* name : {"s.npz", "c.npz"}) {
    const auto r = read_npz(dir / name);
    REQUIRE_MESSAGE(r, r.error().what());
    const auto& a = r->at("a");
    CHECK(a.dtype == "<f4");
    CHECK(a.shape == std::vector<std::size_t>{3, 4});
    for (int k = 0; k < 12; ++k)
      CHECK(a.data[static_cast<std::size_t>(k)] == doctest::Approx(0.5 * k));
    const auto& f = r->at("f");  // C-order view of a Fortran-ordered array
    CHECK(f.shape == std::vector<std::size_t>{2, 3});
    for (int k = 0; k < 6; ++k) CHECK(f.data[static_cast<std::size_t>(k)] == k);
    CHECK(r->at("i").data == std::vector<double>{1, -2, 3, 4});
  }
}

TEST_CASE("io/npz: numpy reads the npz we write") {
  if (!have_numpy()) {
    MESSAGE("numpy not available; skipped");
    return;
  }
  test::ScratchDir dir("npz_ours");
  const std::vector<double> a = {0.25, 1.5, -3, 4};
  const std::vector<NpzEntry> entries = {
      {"depth", encode_npy(a, std::vector<std::size_t>{2, 2}, NpyDtype::kFloat32)}};
  REQUIRE(write_npz(dir / "o.npz", entries, true));
  const std::string cmd =
      "/usr/bin/python3 -c \"import numpy as np; d=np.load('" + (dir / "o.npz").string() +
      "')['depth']; assert d.shape==(2,2) and d.dtype==np.float32 and abs(d.sum()-2.75)<1e-6\"";
  CHECK(test::run_command(cmd) == 0);
}

TEST_CASE("io/npz: corrupt archives give errors naming the file") {
  test::ScratchDir dir("npz_bad");
  REQUIRE(write_file_atomic(dir / "junk.npz", std::string_view("not a zip at all")));
  const auto r = read_npz(dir / "junk.npz");
  REQUIRE_FALSE(r);
  CHECK(r.error().what().find("junk.npz") != std::string::npos);
  const std::vector<double> a(100, 1.0);
  const std::vector<NpzEntry> entries = {
      {"a", encode_npy(a, std::vector<std::size_t>{100}, NpyDtype::kFloat64)}};
  REQUIRE(write_npz(dir / "t.npz", entries, false));
  auto bytes = read_file_bytes(dir / "t.npz").value();
  bytes.erase(bytes.begin() + 200, bytes.begin() + 400);  // cut the middle of the entry
  REQUIRE(write_file_atomic(dir / "t.npz", bytes));
  const auto t = read_npz(dir / "t.npz");
  REQUIRE_FALSE(t);
  CHECK(t.error().what().find("t.npz") != std::string::npos);
}

TEST_CASE("io/npz: a shape whose element count overflows is an error naming the file") {
  // 2^61 elements of 8 bytes: count × width wraps to 0 in 64 bits, which once slipped past the
  // truncation check and reached an allocation.
  test::ScratchDir dir("npz_overflow");
  const std::vector<double> a(4, 1.0);
  std::vector<std::uint8_t> npy = encode_npy(a, std::vector<std::size_t>{4}, NpyDtype::kFloat64);
  std::string text(npy.begin(), npy.end());
  const std::size_t at = text.find("(4,)");
  REQUIRE(at != std::string::npos);
  text.replace(at, 4, "(2305843009213693952,)");
  // Keep the header's length a multiple of 64 as numpy writes it: pad with spaces before '\n'.
  const std::size_t nl = text.find('\n');
  REQUIRE(nl != std::string::npos);
  std::string header = text.substr(10, nl - 10);
  while ((10 + header.size() + 1) % 64 != 0) header += ' ';
  const std::uint16_t len = static_cast<std::uint16_t>(header.size() + 1);
  text = text.substr(0, 8) + std::string(1, static_cast<char>(len & 0xff)) +
         std::string(1, static_cast<char>(len >> 8)) + header + text.substr(nl);
  const std::vector<NpzEntry> entries = {
      {"a", std::vector<std::uint8_t>(text.begin(), text.end())}};
  REQUIRE(write_npz(dir / "big.npz", entries, false));
  const auto r = read_npz(dir / "big.npz");
  REQUIRE_FALSE(r);
  MESSAGE(r.error().what());
  CHECK(r.error().what().find("big.npz") != std::string::npos);
  CHECK(r.error().what().find("elements") != std::string::npos);
}
