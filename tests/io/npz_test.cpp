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

TEST_CASE("io/npz: a flipped bit, an implausible size and a short zip64 record are refused") {
  test::ScratchDir dir("npz_fields");
  const std::vector<double> a(64, 0.5);
  const std::vector<NpzEntry> entries = {
      {"a", encode_npy(a, std::vector<std::size_t>{64}, NpyDtype::kFloat64)}};
  const auto load = [&](const std::vector<std::uint8_t>& bytes, const char* name) {
    REQUIRE(write_file_atomic(dir / name, bytes));
    return read_npz(dir / name);
  };
  const auto le32 = [](std::vector<std::uint8_t>& v, std::size_t at, std::uint32_t x) {
    for (int k = 0; k < 4; ++k) v[at + static_cast<std::size_t>(k)] = (x >> (8 * k)) & 0xFF;
  };
  // The central directory's first record: 46 bytes after "PK\1\2".
  const auto cd_of = [](const std::vector<std::uint8_t>& v) {
    for (std::size_t i = 0; i + 4 <= v.size(); ++i)
      if (v[i] == 'P' && v[i + 1] == 'K' && v[i + 2] == 1 && v[i + 3] == 2) return i;
    return std::string::npos;
  };
  for (bool compress : {false, true}) {
    CAPTURE(compress);
    REQUIRE(write_npz(dir / "ok.npz", entries, compress));
    const auto good = read_file_bytes(dir / "ok.npz").value();
    REQUIRE(read_npz(dir / "ok.npz"));
    const std::size_t cd = cd_of(good);
    REQUIRE(cd != std::string::npos);
    // A value byte flipped inside the stored data: only the CRC can tell (deflate's stream may
    // still decode; a stored entry always does).
    if (!compress) {
      auto flipped = good;
      flipped[30 + 5 + 128 + 8] ^= 0x01;  // local header, "a.npy", the npy header, a value
      const auto r = load(flipped, "flip.npz");
      REQUIRE_FALSE(r);
      CHECK(r.error().what().find("flip.npz: CRC mismatch in zip entry a.npy") !=
            std::string::npos);
    }
    // A 4 GiB − 2 uncompressed size in a 700-byte file: refused before allocating it.
    auto huge = good;
    le32(huge, cd + 24, 0xFFFFFFFEu);
    const auto h = load(huge, "huge.npz");
    REQUIRE_FALSE(h);
    CHECK(h.error().what().find("huge.npz: implausible size") != std::string::npos);
    // Sizes marked zip64 (0xFFFFFFFF) with no zip64 record to hold them.
    auto z64 = good;
    le32(z64, cd + 24, 0xFFFFFFFFu);
    const auto z = load(z64, "z64.npz");
    REQUIRE_FALSE(z);
    CHECK(z.error().what().find("z64.npz") != std::string::npos);
    // A local-header offset far past the end: no wrap back into the file.
    auto far = good;
    le32(far, cd + 42, 0xFFFFFFF0u);
    const auto f = load(far, "far.npz");
    REQUIRE_FALSE(f);
    CHECK(f.error().what().find("far.npz: corrupt zip entry a.npy") != std::string::npos);
  }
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
