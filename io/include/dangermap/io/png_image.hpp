#pragma once
/// @file
/// PNG pictures for reports (libpng, private to io).

#include <cstdint>
#include <string>
#include <vector>

namespace dangermap::io {

/// An 8-bit RGB image, rows top to bottom, 3 bytes per pixel.
struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;  ///< width·height·3 bytes

  RgbImage() = default;
  /// A width × height image filled with one colour.
  RgbImage(int w, int h, std::uint8_t r = 255, std::uint8_t g = 255, std::uint8_t b = 255);
  /// Sets pixel (x, y) when it lies inside the image.
  void set(int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b) noexcept;
  /// Fills the rectangle [x0, x1) × [y0, y1), clipped to the image.
  void fillRect(int x0, int y0, int x1, int y1, std::uint8_t r, std::uint8_t g,
                std::uint8_t b) noexcept;
};

/// Writes `image` as a PNG file (atomically: a temporary file renamed into place). Throws
/// dangermap::Error for an empty or inconsistent image or when the file cannot be written.
void writePng(const std::string& path, const RgbImage& image);

/// Reads an 8-bit RGB PNG written by writePng (for tests). Throws dangermap::Error.
RgbImage readPng(const std::string& path);

}  // namespace dangermap::io
