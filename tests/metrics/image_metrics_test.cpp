#include "mvgsr/metrics/image_metrics.h"

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "mvgsr/core/fs.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/npz.h"
#include "test_util.h"

using namespace mvgsr;

namespace {

/// A smooth colour pattern plus uniform noise of amplitude `noise`, clamped to 0..1.
ImageF smooth_noisy(int width, int height, std::uint32_t seed, double noise) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  ImageF img(width, height, 3);
  const double phase = 0.37 * seed;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int c = 0; c < 3; ++c) {
        const double base =
            0.5 + 0.3 * std::sin(0.13 * x + 0.7 * c + phase) * std::cos(0.09 * y - 0.4 * c);
        img.at(x, y, c) = static_cast<float>(std::clamp(base + noise * u(rng), 0.0, 1.0));
      }
  return img;
}

/// Independent reference of the training SSIM (3DGS convention): a direct 11×11 window sum with
/// zero padding in double, averaged over the entries of pixels that are not ignored.
double reference_train_ssim(const ImageF& xi, const ImageF& yi, const ImageU8* ignore) {
  std::vector<double> g(11);
  double sum = 0;
  for (int k = 0; k < 11; ++k) sum += g[k] = std::exp(-(k - 5) * (k - 5) / (2.0 * 1.5 * 1.5));
  for (double& v : g) v /= sum;
  const double c1 = 1e-4;
  const double c2 = 9e-4;
  double total = 0;
  std::size_t n = 0;
  for (int c = 0; c < xi.channels(); ++c)
    for (int py = 0; py < xi.height(); ++py)
      for (int px = 0; px < xi.width(); ++px) {
        if (ignore != nullptr && ignore->at(px, py) != 0) continue;
        double mx = 0, my = 0, sxx = 0, syy = 0, sxy = 0;
        for (int dy = -5; dy <= 5; ++dy)
          for (int dx = -5; dx <= 5; ++dx) {
            const int qx = px + dx;
            const int qy = py + dy;
            if (qx < 0 || qy < 0 || qx >= xi.width() || qy >= xi.height()) continue;
            const double w = g[dy + 5] * g[dx + 5];
            const double a = xi.at(qx, qy, c);
            const double b = yi.at(qx, qy, c);
            mx += w * a;
            my += w * b;
            sxx += w * a * a;
            syy += w * b * b;
            sxy += w * a * b;
          }
        const double vx = sxx - mx * mx;
        const double vy = syy - my * my;
        const double vxy = sxy - mx * my;
        total +=
            ((2 * mx * my + c1) * (2 * vxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2));
        ++n;
      }
  return total / static_cast<double>(n);
}

ImageU8 random_mask(int width, int height, std::uint32_t seed, double fraction) {
  std::mt19937 rng(seed);
  std::bernoulli_distribution b(fraction);
  ImageU8 m(width, height, 1);
  for (auto& v : m.data()) v = b(rng) ? 255 : 0;
  // Plus a solid block, like a distractor blob.
  for (int y = height / 3; y < height / 2; ++y)
    for (int x = width / 4; x < width / 2; ++x) m.at(x, y) = 255;
  return m;
}

bool have_skimage() {
  return test::run_command("/usr/bin/python3 -c 'import skimage' >/dev/null 2>&1") == 0;
}

struct SkimageValues {
  double ssim = 0;
  double psnr = 0;
};

/// scikit-image's SSIM and PSNR of two images, passed as float32 .npy and cast to float64.
SkimageValues skimage_metrics(const test::ScratchDir& dir, const ImageF& a, const ImageF& b) {
  REQUIRE(write_file_atomic(dir / "a.npy", encode_npy_image(a)));
  REQUIRE(write_file_atomic(dir / "b.npy", encode_npy_image(b)));
  const std::string script = (dir / "metrics.py").string();
  std::ofstream(script)
      << "import sys, numpy as np\n"
         "from skimage.metrics import structural_similarity, peak_signal_noise_ratio\n"
         "d = sys.argv[1]\n"
         "a = np.load(d + '/a.npy').astype(np.float64)\n"
         "b = np.load(d + '/b.npy').astype(np.float64)\n"
         "if a.ndim == 2:\n"
         "    a, b = a[..., None], b[..., None]\n"
         "s = structural_similarity(a, b, channel_axis=-1, data_range=1.0,\n"
         "    gaussian_weights=True, sigma=1.5, use_sample_covariance=False)\n"
         "p = peak_signal_noise_ratio(a, b, data_range=1)\n"
         "print('%.17g %.17g' % (s, p))\n";
  const auto out = dir / "out.txt";
  REQUIRE(test::run_command("/usr/bin/python3 " + script + " " + dir.path().string() + " > " +
                            out.string()) == 0);
  const auto text = read_file_text(out);
  REQUIRE(text);
  std::istringstream in(*text);
  SkimageValues v;
  in >> v.ssim >> v.psnr;
  REQUIRE(!in.fail());
  return v;
}

}  // namespace

TEST_CASE("metrics/ssim: SSIM and PSNR match scikit-image on synthetic and DTU images") {
  if (!have_skimage()) {
    MESSAGE("scikit-image not available under /usr/bin/python3; skipped");
    return;
  }
  test::ScratchDir dir("metrics_skimage");
  struct Case {
    std::string name;
    ImageF a, b;
  };
  std::vector<Case> cases;
  // Odd sizes so that both reflect borders and the crop are exercised; 13×11 is near skimage's
  // minimum.
  cases.push_back(
      {"smooth+noise 67x45", smooth_noisy(67, 45, 1, 0.02), smooth_noisy(67, 45, 1, 0.15)});
  cases.push_back(
      {"different patterns 40x33", smooth_noisy(40, 33, 2, 0.05), smooth_noisy(40, 33, 3, 0.05)});
  cases.push_back(
      {"near-minimal 13x11", smooth_noisy(13, 11, 4, 0.1), smooth_noisy(13, 11, 5, 0.1)});
  {
    ImageF ga(31, 26, 1);
    ImageF gb(31, 26, 1);
    const ImageF ca = smooth_noisy(31, 26, 6, 0.05);
    const ImageF cb = smooth_noisy(31, 26, 6, 0.2);
    for (int y = 0; y < 26; ++y)
      for (int x = 0; x < 31; ++x) {
        ga.at(x, y) = ca.at(x, y, 1);
        gb.at(x, y) = cb.at(x, y, 2);
      }
    cases.push_back({"one channel 31x26", ga, gb});
  }
  const auto dtu = test::dtu_scan24() / "image";
  if (std::filesystem::exists(dtu / "000000.png") && std::filesystem::exists(dtu / "000001.png")) {
    const auto img0 = read_image(dtu / "000000.png");
    const auto img1 = read_image(dtu / "000001.png");
    REQUIRE(img0);
    REQUIRE(img1);
    const ImageF a = resize_area(img0->rgb, 200, 150);
    ImageF noisy = a;
    std::mt19937 rng(7);
    std::normal_distribution<float> n(0.0f, 0.03f);
    for (float& v : noisy.data()) v = std::clamp(v + n(rng), 0.0f, 1.0f);
    cases.push_back({"DTU 000000 vs noisy", a, noisy});
    cases.push_back({"DTU 000000 vs 000001", a, resize_area(img1->rgb, 200, 150)});
  } else {
    MESSAGE("DTU scan24 images not found; only synthetic images compared");
  }
  for (const auto& c : cases) {
    CAPTURE(c.name);
    const auto ref = skimage_metrics(dir, c.a, c.b);
    const double s = ssim(c.a, c.b);
    const double p = psnr(c.a, c.b);
    MESSAGE(c.name << ": ssim " << s << " |diff to skimage| " << std::abs(s - ref.ssim) << ", psnr "
                   << p << " dB |diff| " << std::abs(p - ref.psnr));
    // Asked for: 1e-5 (SSIM) and 1e-6 dB; both sides compute in double, so far tighter holds.
    CHECK(std::abs(s - ref.ssim) < 1e-10);
    CHECK(std::abs(p - ref.psnr) < 1e-9);
  }
}

TEST_CASE("metrics/ssim: identical images give SSIM 1 and PSNR +inf") {
  const ImageF a = smooth_noisy(40, 30, 11, 0.1);
  CHECK(ssim(a, a) == doctest::Approx(1.0).epsilon(1e-12));
  CHECK(std::isinf(psnr(a, a)));
  CHECK(psnr(a, a) > 0);
  const auto r = ssim_with_grad(a, a);
  CHECK(r.value == doctest::Approx(1.0).epsilon(1e-6));
  float max_grad = 0;
  for (const float g : r.grad.data()) max_grad = std::max(max_grad, std::abs(g));
  CHECK(max_grad < 1e-6f);  // SSIM is at its maximum: the gradient vanishes
}

TEST_CASE("metrics/psnr: a valid mask restricts PSNR to the counted pixels") {
  const ImageF a = smooth_noisy(37, 29, 21, 0.0);
  const ImageF b = smooth_noisy(37, 29, 21, 0.2);
  const ImageU8 valid = random_mask(37, 29, 22, 0.5);
  double sum = 0;
  std::size_t n = 0;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x) {
      if (valid.at(x, y) == 0) continue;
      for (int c = 0; c < 3; ++c) {
        const double d = static_cast<double>(a.at(x, y, c)) - b.at(x, y, c);
        sum += d * d;
        ++n;
      }
    }
  const double expected = 10.0 * std::log10(1.0 / (sum / static_cast<double>(n)));
  CHECK(psnr(a, b, &valid) == doctest::Approx(expected).epsilon(1e-12));
  CHECK(psnr(a, b, &valid) != doctest::Approx(psnr(a, b)).epsilon(1e-6));  // the mask matters
  const ImageU8 none(37, 29, 1, 0);
  CHECK(std::isnan(psnr(a, b, &none)));
}

TEST_CASE("metrics/ssim: training SSIM value and gradient match a direct double reference") {
  // FD: central differences of the independent double reference with eps 1e-4 (truncation and
  // rounding error ~1e-10 of the gradient scale). The analytic gradient is computed in float, so
  // the tolerance is |analytic − fd| <= 1e-3·max|fd| + 1e-2·|fd|; observed errors are ~1e-5 of max.
  const int w = 23;
  const int h = 19;
  const ImageF target = smooth_noisy(w, h, 31, 0.1);
  const ImageF rendered = smooth_noisy(w, h, 32, 0.2);
  const ImageU8 ignore = random_mask(w, h, 33, 0.2);
  for (const bool masked : {false, true}) {
    CAPTURE(masked);
    const ImageU8* mask = masked ? &ignore : nullptr;
    const auto r = ssim_with_grad(rendered, target, mask, 1);
    REQUIRE(r.grad.width() == w);
    REQUIRE(r.grad.height() == h);
    REQUIRE(r.grad.channels() == 3);
    // The value is the mean over the counted map entries only (the reference skips ignored ones).
    CHECK(r.value == doctest::Approx(reference_train_ssim(rendered, target, mask)).epsilon(1e-5));
    CHECK(r.counted == (masked ? 3 * static_cast<std::size_t>(
                                         std::count(ignore.data().begin(), ignore.data().end(), 0))
                               : 3 * static_cast<std::size_t>(w * h)));
    if (masked) {
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          if (ignore.at(x, y) != 0)
            for (int c = 0; c < 3; ++c) REQUIRE(r.grad.at(x, y, c) == 0.0f);
    }
    // Sampled coordinates: the four corners and edge midpoints (zero-padding paths) + random ones.
    std::vector<std::array<int, 3>> samples = {{0, 0, 0},         {w - 1, 0, 1}, {0, h - 1, 2},
                                               {w - 1, h - 1, 0}, {w / 2, 0, 1}, {0, h / 2, 2},
                                               {w / 2, h / 2, 0}};
    std::mt19937 rng(34);
    for (int i = 0; i < 40; ++i)
      samples.push_back(
          {static_cast<int>(rng() % w), static_cast<int>(rng() % h), static_cast<int>(rng() % 3)});
    std::vector<double> fd(samples.size());
    double max_fd = 0;
    const double eps = 1e-4;
    for (std::size_t i = 0; i < samples.size(); ++i) {
      const auto [x, y, c] = samples[i];
      if (mask != nullptr && mask->at(x, y) != 0) continue;
      // ImageF holds floats: divide by the float-rounded step actually taken.
      ImageF plus = rendered;
      ImageF minus = rendered;
      plus.at(x, y, c) = static_cast<float>(rendered.at(x, y, c) + eps);
      minus.at(x, y, c) = static_cast<float>(rendered.at(x, y, c) - eps);
      const double step = static_cast<double>(plus.at(x, y, c)) - minus.at(x, y, c);
      fd[i] =
          (reference_train_ssim(plus, target, mask) - reference_train_ssim(minus, target, mask)) /
          step;
      max_fd = std::max(max_fd, std::abs(fd[i]));
    }
    REQUIRE(max_fd > 0);
    double worst = 0;
    for (std::size_t i = 0; i < samples.size(); ++i) {
      const auto [x, y, c] = samples[i];
      if (mask != nullptr && mask->at(x, y) != 0) continue;
      CAPTURE(x);
      CAPTURE(y);
      CAPTURE(c);
      const double g = r.grad.at(x, y, c);
      CHECK(std::abs(g - fd[i]) <= 1e-3 * max_fd + 1e-2 * std::abs(fd[i]));
      worst = std::max(worst, std::abs(g - fd[i]) / max_fd);
    }
    MESSAGE("ssim_with_grad " << std::string(masked ? "masked" : "unmasked")
                              << ": worst |analytic - fd| / max|fd| = " << worst);
  }
}

TEST_CASE("metrics/l1: value and subgradient with and without an ignore mask") {
  const int w = 21;
  const int h = 17;
  const ImageF target = smooth_noisy(w, h, 41, 0.1);
  ImageF rendered = smooth_noisy(w, h, 42, 0.2);
  rendered.at(3, 4, 1) = target.at(3, 4, 1);  // a zero difference: subgradient 0
  const ImageU8 ignore = random_mask(w, h, 43, 0.3);
  for (const bool masked : {false, true}) {
    CAPTURE(masked);
    const ImageU8* mask = masked ? &ignore : nullptr;
    ImageF grad;
    const double value = l1_with_grad(rendered, target, mask, &grad, 1);
    double sum = 0;
    std::size_t n = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        if (mask != nullptr && mask->at(x, y) != 0) continue;
        for (int c = 0; c < 3; ++c) {
          sum += std::abs(static_cast<double>(rendered.at(x, y, c)) - target.at(x, y, c));
          ++n;
        }
      }
    CHECK(value == doctest::Approx(sum / static_cast<double>(n)).epsilon(1e-12));
    CHECK(l1_with_grad(rendered, target, mask, nullptr, 1) == value);
    // Finite differences of the value itself (piecewise linear: exact away from kinks).
    int checked = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < 3; ++c) {
          const float g = grad.at(x, y, c);
          if (mask != nullptr && mask->at(x, y) != 0) {
            REQUIRE(g == 0.0f);
            continue;
          }
          const float d = rendered.at(x, y, c) - target.at(x, y, c);
          if (d == 0.0f) {
            CHECK(g == 0.0f);
            continue;
          }
          if (std::abs(d) < 2e-3f) continue;  // too close to the kink for the FD step
          ImageF plus = rendered;
          ImageF minus = rendered;
          plus.at(x, y, c) += 1e-3f;
          minus.at(x, y, c) -= 1e-3f;
          const double step = static_cast<double>(plus.at(x, y, c)) - minus.at(x, y, c);
          const double fd = (l1_with_grad(plus, target, mask, nullptr, 1) -
                             l1_with_grad(minus, target, mask, nullptr, 1)) /
                            step;
          CHECK(g == doctest::Approx(fd).epsilon(1e-6));
          ++checked;
        }
    CHECK(checked > 100);
  }
  const ImageU8 all(w, h, 1, 255);
  ImageF grad;
  CHECK(l1_with_grad(rendered, target, &all, &grad) == 0.0);
  CHECK(std::all_of(grad.data().begin(), grad.data().end(), [](float g) { return g == 0.0f; }));
}

TEST_CASE("metrics/ssim: results are bit-identical for 1 2 and 3 threads") {
  const ImageF a = smooth_noisy(101, 77, 51, 0.1);
  const ImageF b = smooth_noisy(101, 77, 52, 0.2);
  const ImageU8 ignore = random_mask(101, 77, 53, 0.2);
  const auto r1 = ssim_with_grad(a, b, &ignore, 1);
  ImageF g1;
  const double l1 = l1_with_grad(a, b, &ignore, &g1, 1);
  for (const int threads : {2, 3}) {
    CAPTURE(threads);
    const auto r = ssim_with_grad(a, b, &ignore, threads);
    CHECK(r.value == r1.value);
    CHECK(r.grad == r1.grad);
    ImageF g;
    CHECK(l1_with_grad(a, b, &ignore, &g, threads) == l1);
    CHECK(g == g1);
    CHECK(ssim(a, b, threads) == ssim(a, b, 1));
    CHECK(psnr(a, b, &ignore, threads) == psnr(a, b, &ignore, 1));
  }
}

TEST_CASE("metrics/ssim: a reused SsimLoss gives the same bits as ssim_with_grad") {
  SsimLoss loss(2);
  const ImageF a = smooth_noisy(64, 48, 71, 0.1);
  const ImageF b = smooth_noisy(64, 48, 72, 0.2);
  const ImageF c = smooth_noisy(30, 20, 73, 0.1);
  const ImageF d = smooth_noisy(30, 20, 74, 0.2);
  const ImageU8 ignore = random_mask(64, 48, 75, 0.3);
  const ImageU8 all(30, 20, 1, 255);
  // Alternate masks and shapes so that stale scratch or gradient entries would show.
  for (int round = 0; round < 2; ++round) {
    for (const ImageU8* mask : {&ignore, static_cast<const ImageU8*>(nullptr)}) {
      const auto fresh = ssim_with_grad(a, b, mask, 2);
      const auto& reused = loss.compute(a, b, mask);
      CHECK(reused.value == fresh.value);
      CHECK(reused.counted == fresh.counted);
      CHECK(reused.grad == fresh.grad);
    }
    const auto fresh = ssim_with_grad(c, d, nullptr, 2);
    CHECK(loss.compute(c, d).grad == fresh.grad);
    const auto& none = loss.compute(c, d, &all);
    CHECK(none.value == 1.0);
    CHECK(none.counted == 0);
    CHECK(std::all_of(none.grad.data().begin(), none.grad.data().end(),
                      [](float g) { return g == 0.0f; }));
  }
  // The L1 gradient image is reused the same way.
  ImageF grad;
  const double l1_masked = l1_with_grad(a, b, &ignore, &grad);
  ImageF fresh_grad;
  CHECK(l1_with_grad(a, b, nullptr, &grad) == l1_with_grad(a, b, nullptr, &fresh_grad));
  CHECK(grad == fresh_grad);
  CHECK(l1_with_grad(a, b, &ignore, &grad) == l1_masked);
  CHECK(l1_with_grad(a, b, &ignore, &fresh_grad) == l1_masked);
  CHECK(grad == fresh_grad);
}

TEST_CASE("metrics/ssim: timing of ssim_with_grad at 400x300 and 800x600 RGB") {
  for (const auto& [w, h] : {std::pair{400, 300}, std::pair{800, 600}}) {
    const ImageF a = smooth_noisy(w, h, 61, 0.1);
    const ImageF b = smooth_noisy(w, h, 62, 0.2);
    const ImageU8 ignore = random_mask(w, h, 63, 0.1);
    for (const int threads : {1, 2}) {
      for (const bool reuse : {false, true}) {
        SsimLoss loss(threads);
        std::vector<double> ms;
        double sink = 0;
        for (int i = 0; i < 21; ++i) {
          const auto t0 = std::chrono::steady_clock::now();
          sink += reuse ? loss.compute(a, b, &ignore).value
                        : ssim_with_grad(a, b, &ignore, threads).value;
          const auto t1 = std::chrono::steady_clock::now();
          if (i > 0) ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
        }
        std::sort(ms.begin(), ms.end());
        MESSAGE((reuse ? std::string("SsimLoss::compute") : std::string("ssim_with_grad"))
                << " " << w << "x" << h << " RGB, " << threads << " thread(s): median "
                << ms[ms.size() / 2] << " ms, min " << ms.front() << " ms");
        CHECK(std::isfinite(sink));
      }
    }
  }
}
