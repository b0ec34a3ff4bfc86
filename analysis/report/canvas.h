// A minimal drawing surface with two back ends (SVG text and an OpenCV image), so that one layout routine
// produces both report formats.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace metabench::analysis::draw {

struct Color {
  unsigned char r, g, b;
};

struct Point {
  double x, y;
};

enum class Anchor { kStart, kMiddle, kEnd };

struct Stroke {
  Color color{0, 0, 0};
  double width = 1;
  bool dashed = false;
};

// Coordinates in logical pixels, y down. Text is plain ASCII (the OpenCV back end has no other glyphs).
class Canvas {
 public:
  virtual ~Canvas() = default;
  virtual void polyline(const std::vector<Point>& points, const Stroke& stroke) = 0;
  virtual void rect(double x, double y, double w, double h, const Color* fill, const Stroke* stroke) = 0;
  virtual void circle(double x, double y, double r, const Color& fill, const Stroke* stroke) = 0;
  // A closed polygon (at least 3 points), filled and/or outlined.
  virtual void polygon(const std::vector<Point>& points, const Color* fill, const Stroke* stroke) = 0;
  // `size` is the font height in logical px; `vertical` rotates the text by −90° about (x, y).
  virtual void text(double x, double y, const std::string& s, double size, const Color& color, Anchor anchor,
                    bool bold = false, bool vertical = false) = 0;
  // The advance width of `s` in logical px as this back end draws it (the SVG back end, whose viewer picks
  // the font, errs on the wide side), for laying labels out without overlaps.
  virtual double textWidth(const std::string& s, double size, bool bold = false) const = 0;
  // Clip following polylines to a rectangle (one level); clearClip() ends it.
  virtual void clip(double x, double y, double w, double h) = 0;
  virtual void clearClip() = 0;
};

std::unique_ptr<Canvas> makeSvgCanvas(double width, double height);
std::string svgText(Canvas& svg_canvas);  // the document of a canvas from makeSvgCanvas()

std::unique_ptr<Canvas> makeImageCanvas(double width, double height, double scale);
std::vector<unsigned char> pngBytes(Canvas& image_canvas);  // of a canvas from makeImageCanvas()

// A `width` × `height` picture drawn with `paint`: as an SVG document, or as PNG bytes rendered at `scale`.
// Every report's SVG, PNG and file output goes through these, so a report only says how to paint itself.
std::string svgPicture(double width, double height, const std::function<void(Canvas&)>& paint);
std::vector<unsigned char> pngPicture(double width, double height, const std::function<void(Canvas&)>& paint,
                                      double scale = 1.5);

// Draws a `width` × `height` picture with `paint` and writes it as SVG or as PNG (rendered at `png_scale`),
// chosen by the extension of `path` (.svg / .png, case-insensitive). Throws std::invalid_argument for another
// extension and std::runtime_error when the file cannot be written.
void writePicture(const std::string& path, double width, double height,
                  const std::function<void(Canvas&)>& paint, double png_scale = 1.5);

}  // namespace metabench::analysis::draw
