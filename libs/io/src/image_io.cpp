#include "mvgsr/io/image_io.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "mvgsr/core/fs.h"

namespace mvgsr {

namespace {

Result<cv::Mat> imread_checked(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec))
    return fail(ErrorCode::kNotFound, path.string() + ": file does not exist");
  cv::Mat m;
  try {
    m = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kParse, path.string() + ": cannot decode image: " + e.what());
  }
  if (m.empty())
    return fail(ErrorCode::kParse,
                path.string() + ": cannot decode image (corrupt or not an image)");
  if (m.depth() != CV_8U && m.depth() != CV_16U && m.depth() != CV_32F)
    return fail(ErrorCode::kUnsupported,
                path.string() + ": unsupported pixel depth (need 8/16-bit or float)");
  return m;
}

double range_of(const cv::Mat& m) {
  return m.depth() == CV_8U ? 255.0 : (m.depth() == CV_16U ? 65535.0 : 1.0);
}

Result<void> imwrite_atomic(const std::filesystem::path& path, const cv::Mat& m) {
  MVGSR_TRY_VOID(ensure_dir(path.parent_path()));
  const auto tmp = temp_sibling(path);
  bool okw = false;
  try {
    okw = cv::imwrite(tmp.string(), m);
  } catch (const cv::Exception& e) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    return fail(ErrorCode::kIo, path.string() + ": cannot encode: " + e.what());
  }
  if (!okw) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    return fail(ErrorCode::kIo, path.string() + ": cannot write image");
  }
  return commit_temp(tmp, path);
}

}  // namespace

Result<LoadedImage> read_image(const std::filesystem::path& path) {
  const cv::Mat m = MVGSR_TRY(imread_checked(path));
  const double range = range_of(m);
  cv::Mat rgb, alpha;
  switch (m.channels()) {
    case 1:
      cv::cvtColor(m, rgb, cv::COLOR_GRAY2RGB);
      break;
    case 3:
      cv::cvtColor(m, rgb, cv::COLOR_BGR2RGB);
      break;
    case 4: {
      cv::cvtColor(m, rgb, cv::COLOR_BGRA2RGB);
      cv::extractChannel(m, alpha, 3);
      break;
    }
    default:
      return fail(ErrorCode::kUnsupported,
                  path.string() + ": unsupported channel count " + std::to_string(m.channels()));
  }
  cv::Mat f;
  rgb.convertTo(f, CV_32FC3, 1.0 / range);
  LoadedImage out;
  out.bit_depth = m.depth() == CV_8U ? 8 : (m.depth() == CV_16U ? 16 : 32);
  out.rgb = ImageF(f.cols, f.rows, 3);
  for (int y = 0; y < f.rows; ++y) std::copy_n(f.ptr<float>(y), f.cols * 3, out.rgb.row(y).data());
  if (!alpha.empty()) {
    ImageU8 a(alpha.cols, alpha.rows, 1);
    for (int y = 0; y < alpha.rows; ++y)
      for (int x = 0; x < alpha.cols; ++x) {
        const double v = alpha.depth() == CV_8U    ? alpha.at<std::uint8_t>(y, x)
                         : alpha.depth() == CV_16U ? alpha.at<std::uint16_t>(y, x)
                                                   : alpha.at<float>(y, x);
        a.at(x, y) = v >= 0.5 * range ? 255 : 0;
      }
    out.alpha = std::move(a);
  }
  return out;
}

Result<ImageU8> read_mask(const std::filesystem::path& path) {
  const cv::Mat m = MVGSR_TRY(imread_checked(path));
  const double range = range_of(m);
  cv::Mat gray;
  if (m.channels() == 4)
    cv::extractChannel(m, gray, 3);
  else if (m.channels() == 3)
    cv::extractChannel(m, gray, 0);  // masks store equal channels
  else
    gray = m;
  ImageU8 out(gray.cols, gray.rows, 1);
  cv::Mat g64;
  gray.convertTo(g64, CV_64F);
  for (int y = 0; y < gray.rows; ++y)
    for (int x = 0; x < gray.cols; ++x)
      out.at(x, y) = g64.at<double>(y, x) >= 0.5 * range ? 255 : 0;
  return out;
}

Result<void> write_image(const std::filesystem::path& path, const ImageF& rgb) {
  MVGSR_CHECK(rgb.channels() == 3 || rgb.channels() == 1, "write_image needs 1 or 3 channels");
  cv::Mat f(rgb.height(), rgb.width(), rgb.channels() == 3 ? CV_32FC3 : CV_32FC1,
            const_cast<float*>(rgb.data().data()));
  cv::Mat u8, bgr;
  f.convertTo(u8, rgb.channels() == 3 ? CV_8UC3 : CV_8UC1, 255.0);  // saturating, rounds
  if (rgb.channels() == 3)
    cv::cvtColor(u8, bgr, cv::COLOR_RGB2BGR);
  else
    bgr = u8;
  return imwrite_atomic(path, bgr);
}

Result<void> write_image16(const std::filesystem::path& path, const ImageF& img) {
  MVGSR_CHECK(img.channels() == 3 || img.channels() == 1, "write_image16 needs 1 or 3 channels");
  cv::Mat f(img.height(), img.width(), img.channels() == 3 ? CV_32FC3 : CV_32FC1,
            const_cast<float*>(img.data().data()));
  cv::Mat u16, out;
  f.convertTo(u16, img.channels() == 3 ? CV_16UC3 : CV_16UC1, 65535.0);
  if (img.channels() == 3)
    cv::cvtColor(u16, out, cv::COLOR_RGB2BGR);
  else
    out = u16;
  return imwrite_atomic(path, out);
}

Result<void> write_mask(const std::filesystem::path& path, const ImageU8& mask) {
  MVGSR_CHECK(mask.channels() == 1, "write_mask needs 1 channel");
  const cv::Mat m(mask.height(), mask.width(), CV_8UC1,
                  const_cast<std::uint8_t*>(mask.data().data()));
  return imwrite_atomic(path, m);
}

Result<void> write_float_tiff(const std::filesystem::path& path, const ImageF& img) {
  MVGSR_CHECK(img.channels() == 1, "write_float_tiff needs 1 channel");
  const cv::Mat m(img.height(), img.width(), CV_32FC1, const_cast<float*>(img.data().data()));
  return imwrite_atomic(path, m);
}

ImageF resize_area(const ImageF& img, int width, int height) {
  if (img.width() == width && img.height() == height) return img;
  const int type = img.channels() == 3 ? CV_32FC3 : CV_32FC1;
  const cv::Mat src(img.height(), img.width(), type, const_cast<float*>(img.data().data()));
  cv::Mat dst;
  cv::resize(src, dst, cv::Size(width, height), 0, 0,
             width < img.width() ? cv::INTER_AREA : cv::INTER_LINEAR);
  ImageF out(width, height, img.channels());
  for (int y = 0; y < height; ++y)
    std::copy_n(dst.ptr<float>(y), width * img.channels(), out.row(y).data());
  return out;
}

ImageU8 resize_nearest(const ImageU8& mask, int width, int height) {
  if (mask.width() == width && mask.height() == height) return mask;
  const cv::Mat src(mask.height(), mask.width(), CV_8UC1,
                    const_cast<std::uint8_t*>(mask.data().data()));
  cv::Mat dst;
  cv::resize(src, dst, cv::Size(width, height), 0, 0, cv::INTER_NEAREST);
  ImageU8 out(width, height, 1);
  for (int y = 0; y < height; ++y) std::copy_n(dst.ptr<std::uint8_t>(y), width, out.row(y).data());
  return out;
}

std::optional<std::filesystem::path> find_image_file(const std::filesystem::path& dir,
                                                     const std::string& stem) {
  for (const char* ext : {".png", ".jpg", ".jpeg", ".PNG", ".JPG", ".JPEG", ".tif", ".tiff"}) {
    auto p = dir / (stem + ext);
    std::error_code ec;
    if (std::filesystem::exists(p, ec)) return p;
  }
  return std::nullopt;
}

}  // namespace mvgsr
