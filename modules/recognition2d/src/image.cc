#include "percept/recognition2d/image.h"

#include <fstream>
#include <iterator>

#include "opencv_image.h"

namespace percept::recognition2d {

StatusOr<Image> ReadImage(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound(path + ": cannot open the image file");
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (bytes.empty()) return ParseError(path + ": the file is empty, expected an image");
  cv::Mat decoded;
  try {
    const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8U,
                         const_cast<char*>(bytes.data()));
    decoded = cv::imdecode(buffer, cv::IMREAD_UNCHANGED | cv::IMREAD_ANYDEPTH |
                                       cv::IMREAD_ANYCOLOR);
  } catch (const cv::Exception& e) {
    return ParseError(path + ": cannot decode the image: " + e.err);
  }
  if (decoded.empty()) {
    return ParseError(path + ": cannot decode the image (" + std::to_string(bytes.size()) +
                      " bytes): not an image format OpenCV reads, or corrupt");
  }
  if (decoded.depth() != CV_8U && decoded.depth() != CV_16U) {
    return ParseError(path + ": unsupported pixel depth (OpenCV depth " +
                      std::to_string(decoded.depth()) + "), expected 8- or 16-bit samples");
  }
  if (decoded.channels() == 2) {
    cv::extractChannel(decoded, decoded, 0);
  } else if (decoded.channels() == 4) {
    cv::cvtColor(decoded, decoded, cv::COLOR_BGRA2BGR);
  } else if (decoded.channels() != 1 && decoded.channels() != 3) {
    return ParseError(path + ": unsupported image with " + std::to_string(decoded.channels()) +
                      " channels, expected 1 to 4");
  }
  return internal::FromMat(decoded);
}

Image ResizeImage(const Image& image, int width, int height) {
  if (image.empty() || width <= 0 || height <= 0) return Image{};
  const cv::Mat src = internal::AsMat(image);
  cv::Mat dst;
  const bool shrink = width < image.width && height < image.height;
  cv::resize(src, dst, cv::Size(width, height), 0, 0,
             shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
  return internal::FromMat(dst);
}

Image ToGrey(const Image& image) {
  if (image.channels == 1) return image;
  cv::Mat grey;
  cv::cvtColor(internal::AsMat(image), grey, cv::COLOR_BGR2GRAY);
  return internal::FromMat(grey);
}

}  // namespace percept::recognition2d
