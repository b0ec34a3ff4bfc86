// SVG and OpenCV back ends of the report drawing surface.
#include "analysis/report/canvas.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace metabench::analysis::draw {

namespace {

std::string hex(const Color& c) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "#%02x%02x%02x", c.r, c.g, c.b);
  return buf;
}

std::string escape(const std::string& s) {
  std::string out;
  for (char ch : s) {
    switch (ch) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += ch;
    }
  }
  return out;
}

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}

class SvgCanvas final : public Canvas {
 public:
  SvgCanvas(double w, double h) : w_(w), h_(h) {}
  void polyline(const std::vector<Point>& p, const Stroke& s) override {
    if (p.size() < 2) return;
    body_ << "<polyline fill=\"none\" stroke=\"" << hex(s.color) << "\" stroke-width=\"" << num(s.width)
          << "\" stroke-linejoin=\"round\" stroke-linecap=\"round\"";
    if (s.dashed)
      body_ << " stroke-dasharray=\"" << num(4 * s.width + 2) << ' ' << num(3 * s.width + 2) << "\"";
    if (clipping_) body_ << " clip-path=\"url(#c" << clip_id_ << ")\"";
    body_ << " points=\"";
    for (const auto& q : p) body_ << num(q.x) << ',' << num(q.y) << ' ';
    body_ << "\"/>\n";
  }
  void rect(double x, double y, double w, double h, const Color* fill, const Stroke* stroke) override {
    body_ << "<rect x=\"" << num(x) << "\" y=\"" << num(y) << "\" width=\"" << num(w) << "\" height=\""
          << num(h) << "\" fill=\"" << (fill ? hex(*fill) : "none") << "\"";
    if (stroke)
      body_ << " stroke=\"" << hex(stroke->color) << "\" stroke-width=\"" << num(stroke->width) << "\"";
    body_ << "/>\n";
  }
  void circle(double x, double y, double r, const Color& fill, const Stroke* stroke) override {
    body_ << "<circle cx=\"" << num(x) << "\" cy=\"" << num(y) << "\" r=\"" << num(r) << "\" fill=\""
          << hex(fill) << "\"";
    if (stroke)
      body_ << " stroke=\"" << hex(stroke->color) << "\" stroke-width=\"" << num(stroke->width) << "\"";
    body_ << "/>\n";
  }
  void polygon(const std::vector<Point>& p, const Color* fill, const Stroke* stroke) override {
    if (p.size() < 3) return;
    body_ << "<polygon fill=\"" << (fill ? hex(*fill) : "none") << "\"";
    if (stroke) {
      body_ << " stroke=\"" << hex(stroke->color) << "\" stroke-width=\"" << num(stroke->width)
            << "\" stroke-linejoin=\"round\"";
      if (stroke->dashed)
        body_ << " stroke-dasharray=\"" << num(4 * stroke->width + 2) << ' ' << num(3 * stroke->width + 2)
              << "\"";
    }
    body_ << " points=\"";
    for (const auto& q : p) body_ << num(q.x) << ',' << num(q.y) << ' ';
    body_ << "\"/>\n";
  }
  void text(double x, double y, const std::string& s, double size, const Color& c, Anchor a, bool bold,
            bool vertical) override {
    const char* anchor = a == Anchor::kStart ? "start" : a == Anchor::kMiddle ? "middle" : "end";
    body_ << "<text x=\"" << num(x) << "\" y=\"" << num(y) << "\" font-size=\"" << num(size) << "\" fill=\""
          << hex(c) << "\" text-anchor=\"" << anchor << "\"";
    if (bold) body_ << " font-weight=\"bold\"";
    if (vertical) body_ << " transform=\"rotate(-90 " << num(x) << ' ' << num(y) << ")\"";
    body_ << ">" << escape(s) << "</text>\n";
  }
  double textWidth(const std::string& s, double size, bool bold) const override {
    // Helvetica/Arial average about 0.5 em for lower case; 0.6 em covers capitals and digits.
    return static_cast<double>(s.size()) * size * (bold ? 0.64 : 0.6);
  }
  void clip(double x, double y, double w, double h) override {
    ++clip_id_;
    clipping_ = true;
    body_ << "<clipPath id=\"c" << clip_id_ << "\"><rect x=\"" << num(x) << "\" y=\"" << num(y)
          << "\" width=\"" << num(w) << "\" height=\"" << num(h) << "\"/></clipPath>\n";
  }
  void clearClip() override { clipping_ = false; }
  std::string document() const {
    std::ostringstream out;
    out << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
        << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << num(w_) << "\" height=\"" << num(h_)
        << "\" viewBox=\"0 0 " << num(w_) << ' ' << num(h_)
        << "\" font-family=\"Helvetica, Arial, sans-serif\">\n"
        << "<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n"
        << body_.str() << "</svg>\n";
    return out.str();
  }

 private:
  double w_, h_;
  std::ostringstream body_;
  int clip_id_ = 0;
  bool clipping_ = false;
};

class ImageCanvas final : public Canvas {
 public:
  ImageCanvas(double w, double h, double scale)
      : scale_(scale),
        image_(static_cast<int>(std::lround(h * scale)), static_cast<int>(std::lround(w * scale)), CV_8UC3,
               cv::Scalar(255, 255, 255)) {
    clip_ = cv::Rect(0, 0, image_.cols, image_.rows);
  }
  void polyline(const std::vector<Point>& p, const Stroke& s) override {
    if (p.size() < 2) return;
    cv::Mat roi = image_(clip_);
    const int thick = std::max(1, static_cast<int>(std::lround(s.width * scale_)));
    const cv::Point offset(clip_.x, clip_.y);
    if (!s.dashed) {
      std::vector<cv::Point> pts;
      for (const auto& q : p) pts.push_back(px(q) - offset * 16);
      cv::polylines(roi, pts, false, bgr(s.color), thick, cv::LINE_AA, 4);
      return;
    }
    // Dashes along the arc length. The position within the dash period is carried from segment to segment
    // and every step moves on by at least kEps: a period position recomputed from a growing sum (fmod) can
    // fall a rounding error short of a dash end and never get past it.
    const double on = (4 * s.width + 2) * scale_ * 16, off = (3 * s.width + 2) * scale_ * 16;
    constexpr double kEps = 1e-6;
    double pos = 0;  // within the period [0, on + off): dash first, then gap
    for (std::size_t i = 1; i < p.size(); ++i) {
      cv::Point2d a(p[i - 1].x * scale_ * 16, p[i - 1].y * scale_ * 16),
          b(p[i].x * scale_ * 16, p[i].y * scale_ * 16);
      const double len = std::hypot(b.x - a.x, b.y - a.y);
      double t = 0;
      while (len - t > kEps) {
        if (pos >= on + off - kEps) pos = 0;
        const bool drawing = pos < on - kEps;
        const double step = std::min((drawing ? on : on + off) - pos, len - t);
        if (drawing) {
          cv::Point2d u = a + (b - a) * (t / len), v = a + (b - a) * ((t + step) / len);
          cv::line(roi, cv::Point(u) - offset * 16, cv::Point(v) - offset * 16, bgr(s.color), thick,
                   cv::LINE_AA, 4);
        }
        t += step;
        pos += step;
      }
    }
  }
  void rect(double x, double y, double w, double h, const Color* fill, const Stroke* stroke) override {
    cv::Rect r(px({x, y}) / 16, px({x + w, y + h}) / 16);
    if (fill) cv::rectangle(image_, r, bgr(*fill), cv::FILLED, cv::LINE_8);
    if (stroke) {
      cv::rectangle(image_, r, bgr(stroke->color),
                    std::max(1, static_cast<int>(std::lround(stroke->width * scale_))), cv::LINE_8);
    }
  }
  void circle(double x, double y, double r, const Color& fill, const Stroke* stroke) override {
    cv::circle(image_, px({x, y}), static_cast<int>(std::lround(r * scale_ * 16)), bgr(fill), cv::FILLED,
               cv::LINE_AA, 4);
    if (stroke) {
      cv::circle(image_, px({x, y}), static_cast<int>(std::lround(r * scale_ * 16)), bgr(stroke->color),
                 std::max(1, static_cast<int>(std::lround(stroke->width * scale_))), cv::LINE_AA, 4);
    }
  }
  void polygon(const std::vector<Point>& p, const Color* fill, const Stroke* stroke) override {
    if (p.size() < 3) return;
    std::vector<cv::Point> pts;
    for (const auto& q : p) pts.push_back(px(q));
    if (fill) cv::fillPoly(image_, std::vector<std::vector<cv::Point>>{pts}, bgr(*fill), cv::LINE_AA, 4);
    if (stroke) {
      if (stroke->dashed) {
        std::vector<Point> closed = p;
        closed.push_back(p.front());
        polyline(closed, *stroke);
      } else {
        cv::polylines(image_, pts, true, bgr(stroke->color),
                      std::max(1, static_cast<int>(std::lround(stroke->width * scale_))), cv::LINE_AA, 4);
      }
    }
  }
  void text(double x, double y, const std::string& s, double size, const Color& c, Anchor a, bool bold,
            bool vertical) override {
    const int face = cv::FONT_HERSHEY_SIMPLEX;
    // Hershey simplex: a font scale of 1 is about 22 px of cap height + descender; size is the em height.
    const double font_scale = size * scale_ / 30.0;
    const int thick = bold ? std::max(2, static_cast<int>(std::lround(font_scale * 2.6)))
                           : std::max(1, static_cast<int>(std::lround(font_scale * 1.4)));
    int base = 0;
    cv::Size sz = cv::getTextSize(s, face, font_scale, thick, &base);
    if (!vertical) {
      double x0 = x * scale_;
      if (a == Anchor::kMiddle) x0 -= sz.width / 2.0;
      if (a == Anchor::kEnd) x0 -= sz.width;
      cv::putText(image_, s,
                  cv::Point(static_cast<int>(std::lround(x0)), static_cast<int>(std::lround(y * scale_))),
                  face, font_scale, bgr(c), thick, cv::LINE_AA);
      return;
    }
    // Vertical: render horizontally into a patch and rotate it.
    cv::Mat patch(sz.height + base + 4, sz.width + 4, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(patch, s, cv::Point(2, sz.height + 2), face, font_scale, bgr(c), thick, cv::LINE_AA);
    cv::Mat rotated;
    cv::rotate(patch, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
    // (x, y) is the baseline point of the text's anchor; the rotated text runs upwards.
    double cy = y * scale_;
    if (a == Anchor::kMiddle) cy += rotated.rows / 2.0;
    if (a == Anchor::kStart) cy += 0;
    if (a == Anchor::kEnd) cy += rotated.rows;
    int left = static_cast<int>(std::lround(x * scale_ - (sz.height + 2)));
    int top = static_cast<int>(std::lround(cy - rotated.rows));
    cv::Rect dst(left, top, rotated.cols, rotated.rows);
    cv::Rect bounds(0, 0, image_.cols, image_.rows);
    cv::Rect inside = dst & bounds;
    if (inside.area() == 0) return;
    cv::Mat src = rotated(cv::Rect(inside.x - dst.x, inside.y - dst.y, inside.width, inside.height));
    cv::Mat target = image_(inside);
    cv::min(target, src, target);  // dark text over a light background
  }
  double textWidth(const std::string& s, double size, bool bold) const override {
    const double font_scale = size * scale_ / 30.0;
    const int thick = bold ? std::max(2, static_cast<int>(std::lround(font_scale * 2.6)))
                           : std::max(1, static_cast<int>(std::lround(font_scale * 1.4)));
    int base = 0;
    return cv::getTextSize(s, cv::FONT_HERSHEY_SIMPLEX, font_scale, thick, &base).width / scale_;
  }
  void clip(double x, double y, double w, double h) override {
    cv::Rect r(static_cast<int>(std::floor(x * scale_)), static_cast<int>(std::floor(y * scale_)),
               static_cast<int>(std::ceil(w * scale_)), static_cast<int>(std::ceil(h * scale_)));
    clip_ = r & cv::Rect(0, 0, image_.cols, image_.rows);
  }
  void clearClip() override { clip_ = cv::Rect(0, 0, image_.cols, image_.rows); }
  std::vector<unsigned char> png() const {
    std::vector<unsigned char> out;
    if (!cv::imencode(".png", image_, out)) throw std::runtime_error("PNG encoding failed");
    return out;
  }

 private:
  // Sub-pixel points (4 fractional bits) for anti-aliased drawing.
  cv::Point px(const Point& p) const {
    return {static_cast<int>(std::lround(p.x * scale_ * 16)),
            static_cast<int>(std::lround(p.y * scale_ * 16))};
  }
  static cv::Scalar bgr(const Color& c) { return cv::Scalar(c.b, c.g, c.r); }

  double scale_;
  cv::Mat image_;
  cv::Rect clip_;
};

}  // namespace

std::unique_ptr<Canvas> makeSvgCanvas(double w, double h) {
  return std::make_unique<SvgCanvas>(w, h);
}
std::string svgText(Canvas& c) {
  return dynamic_cast<SvgCanvas&>(c).document();
}
std::unique_ptr<Canvas> makeImageCanvas(double w, double h, double scale) {
  return std::make_unique<ImageCanvas>(w, h, scale);
}
std::vector<unsigned char> pngBytes(Canvas& c) {
  return dynamic_cast<ImageCanvas&>(c).png();
}

std::string svgPicture(double width, double height, const std::function<void(Canvas&)>& paint) {
  auto c = makeSvgCanvas(width, height);
  paint(*c);
  return svgText(*c);
}

std::vector<unsigned char> pngPicture(double width, double height, const std::function<void(Canvas&)>& paint,
                                      double scale) {
  auto c = makeImageCanvas(width, height, scale);
  paint(*c);
  return pngBytes(*c);
}

void writePicture(const std::string& path, double width, double height,
                  const std::function<void(Canvas&)>& paint, double png_scale) {
  std::string lower = path;
  for (char& ch : lower) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  auto ends = [&](const std::string& ext) {
    return lower.size() >= ext.size() && lower.compare(lower.size() - ext.size(), ext.size(), ext) == 0;
  };
  std::string bytes;
  if (ends(".svg")) {
    bytes = svgPicture(width, height, paint);
  } else if (ends(".png")) {
    const auto png = pngPicture(width, height, paint, png_scale);
    bytes.assign(png.begin(), png.end());
  } else {
    throw std::invalid_argument("report file '" + path + "' must end in .svg or .png");
  }
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::runtime_error("cannot write report file '" + path + "'");
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) throw std::runtime_error("writing report file '" + path + "' failed");
}

}  // namespace metabench::analysis::draw
