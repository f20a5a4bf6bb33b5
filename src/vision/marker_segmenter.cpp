#include "engarde/vision/marker_segmenter.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace engarde {

const char* to_string(MarkerMiss m) {
  switch (m) {
    case MarkerMiss::kNone: return "seen";
    case MarkerMiss::kNoPixels: return "no pixels";
    case MarkerMiss::kTooSmall: return "too small";
    case MarkerMiss::kAmbiguous: return "ambiguous";
    case MarkerMiss::kAtImageEdge: return "at the edge";
    case MarkerMiss::kAsymmetric: return "asymmetric";
    case MarkerMiss::kLowConfidence: return "low confidence";
  }
  return "?";
}

SwordPixels MarkerDetections::pixels() const {
  SwordPixels p;
  p.tip_seen = tip().seen;
  p.base_seen = base().seen;
  if (p.tip_seen) p.tip = tip().pixel;
  if (p.base_seen) p.base = base().pixel;
  p.tip_confidence = p.tip_seen ? tip().confidence : 1.0;
  p.base_confidence = p.base_seen ? base().confidence : 1.0;
  return p;
}

namespace {

// Hue of an 8-bit RGB colour in OpenCV's 8-bit HSV units (0..180, 2 deg each).
double cv_hue(const Vec3& rgb) {
  const double mx = rgb.maxCoeff(), mn = rgb.minCoeff(), d = mx - mn;
  if (d <= 0) return 0.0;
  double h = mx == rgb[0] ? (rgb[1] - rgb[2]) / d : mx == rgb[1] ? 2 + (rgb[2] - rgb[0]) / d : 4 + (rgb[0] - rgb[1]) / d;
  h *= 30.0;  // 60 deg per sextant, halved
  return h < 0 ? h + 180.0 : h;
}

// Hue distance on OpenCV's circle of 180.
double hue_distance(double a, double b) {
  const double d = std::abs(a - b);
  return std::min(d, 180.0 - d);
}

// Weighted image moments of a small float image (pixel centres at integer coordinates).
struct Moments {
  double m00 = 0, cx = 0, cy = 0;
};
Moments centroid(const cv::Mat& w) {
  Moments m;
  double sx = 0, sy = 0;
  for (int y = 0; y < w.rows; ++y) {
    const float* row = w.ptr<float>(y);
    for (int x = 0; x < w.cols; ++x) {
      const double v = row[x];
      m.m00 += v;
      sx += v * x;
      sy += v * y;
    }
  }
  if (m.m00 > 0) m.cx = sx / m.m00, m.cy = sy / m.m00;
  return m;
}

// Bilinear sample of w at (x, y); 0 outside.
float sample(const cv::Mat& w, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const double fx = x - x0, fy = y - y0;
  auto at = [&](int xx, int yy) -> double {
    return xx < 0 || yy < 0 || xx >= w.cols || yy >= w.rows ? 0.0 : w.at<float>(yy, xx);
  };
  return static_cast<float>((1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) +
                            fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1)));
}

}  // namespace

MarkerSegmenter::MarkerSegmenter(const PinholeCamera& camera, const MarkerSegmenterOptions& options)
    : camera_(camera), o_(options) {
  hue_[0] = cv_hue(o_.tip_rgb);
  hue_[1] = cv_hue(o_.base_rgb);
}

MarkerDetections MarkerSegmenter::segment(const cv::Mat& bgr) {
  MarkerDetections d;
  d.marker[0] = find(bgr, {0, 0}, Marker::kTip);
  d.marker[1] = find(bgr, {0, 0}, Marker::kBase);
  return d;
}

MarkerDetection MarkerSegmenter::segment(const cv::Mat& tile, cv::Point origin, Marker which) {
  return find(tile, origin, which);
}

MarkerDetection MarkerSegmenter::find(const cv::Mat& tile, cv::Point origin, Marker which) {
  MarkerDetection det;
  if (tile.empty()) return det;
  CV_Assert(tile.type() == CV_8UC3);
  const int k = static_cast<int>(which);
  const Vec3& rgb = k == 0 ? o_.tip_rgb : o_.base_rgb;
  const double hue = hue_[k], tol = 0.5 * o_.hue_tolerance_deg;  // OpenCV hue units

  // 1. Colour threshold in HSV (the hue window may wrap around red).
  cv::cvtColor(tile, hsv_, cv::COLOR_BGR2HSV);
  const double smin = o_.min_saturation * 255.0, vmin = o_.min_value * 255.0;
  const double lo = hue - tol, hi = hue + tol;
  cv::inRange(hsv_, cv::Scalar(std::max(lo, 0.0), smin, vmin), cv::Scalar(std::min(hi, 180.0), 255, 255), mask_);
  if (lo < 0 || hi > 180) {
    const double wlo = lo < 0 ? lo + 180 : 0.0, whi = hi > 180 ? hi - 180 : -1.0;
    cv::inRange(hsv_, cv::Scalar(lo < 0 ? wlo : 0.0, smin, vmin), cv::Scalar(lo < 0 ? 180.0 : whi, 255, 255), mask2_);
    cv::bitwise_or(mask_, mask2_, mask_);
  }

  // 2. Connected components: the largest is the marker, unless another is nearly as large.
  const int n = cv::connectedComponentsWithStats(mask_, labels_, stats_, centroids_, 8, CV_32S);
  int best = 0, best_area = 0, second_area = 0;
  for (int i = 1; i < n; ++i) {
    const int a = stats_.at<int>(i, cv::CC_STAT_AREA);
    if (a > best_area) {
      second_area = best_area;
      best_area = a;
      best = i;
    } else if (a > second_area) {
      second_area = a;
    }
  }
  det.area_px = best_area;
  if (best == 0) return det;  // kNoPixels
  if (best_area < o_.min_area_px) {
    det.miss = MarkerMiss::kTooSmall;
    return det;
  }
  if (second_area >= o_.min_area_px && second_area >= o_.ambiguity_ratio * best_area) {
    det.miss = MarkerMiss::kAmbiguous;
    return det;
  }
  const cv::Rect box(stats_.at<int>(best, cv::CC_STAT_LEFT), stats_.at<int>(best, cv::CC_STAT_TOP),
                     stats_.at<int>(best, cv::CC_STAT_WIDTH), stats_.at<int>(best, cv::CC_STAT_HEIGHT));
  if (box.x == 0 || box.y == 0 || box.x + box.width == tile.cols || box.y + box.height == tile.rows) {
    det.miss = MarkerMiss::kAtImageEdge;
    return det;
  }

  // 3. Weights: the pixel's chroma (max - min channel), which over the grey scene grows linearly
  // with the marker's coverage of the pixel, so the centroid is sub-pixel. The component's pixels
  // and, around it, the anti-aliased and blurred rim of the marker's hue that the threshold cut off.
  const int margin = 2;
  const cv::Rect roi = (box + cv::Size(2 * margin, 2 * margin) - cv::Point(margin, margin)) &
                       cv::Rect(0, 0, tile.cols, tile.rows);
  cv::Mat w(roi.size(), CV_32F);
  double peak = 0.0;
  for (int y = 0; y < roi.height; ++y) {
    const cv::Vec3b* px = tile.ptr<cv::Vec3b>(roi.y + y) + roi.x;
    const cv::Vec3b* hv = hsv_.ptr<cv::Vec3b>(roi.y + y) + roi.x;
    const int* lab = labels_.ptr<int>(roi.y + y) + roi.x;
    float* out = w.ptr<float>(y);
    for (int x = 0; x < roi.width; ++x) {
      const int mx = std::max({px[x][0], px[x][1], px[x][2]}), mn = std::min({px[x][0], px[x][1], px[x][2]});
      const double chroma = mx - mn;
      float v = 0.f;
      if (lab[x] == best) v = static_cast<float>(chroma);
      else if (lab[x] == 0 && chroma >= 8.0 && hue_distance(hv[x][0], hue) <= tol) v = static_cast<float>(chroma);
      out[x] = v;
      if (lab[x] == best) peak = std::max(peak, chroma);
    }
  }
  const Moments m = centroid(w);
  if (!(m.m00 > 0)) return det;

  // 4. Symmetry: a whole marker, still or blurred along a line (a disk swept into a stadium), is
  // symmetric about its centroid; a marker partly hidden is not. The mass its reflection through
  // the centroid fails to match, times half its extent, bounds how far the centroid moved.
  double mismatch = 0.0;
  for (int y = 0; y < w.rows; ++y) {
    const float* row = w.ptr<float>(y);
    for (int x = 0; x < w.cols; ++x) mismatch += std::abs(row[x] - sample(w, 2 * m.cx - x, 2 * m.cy - y));
  }
  const double unmatched = 0.5 * mismatch / m.m00;  // fraction of mass, 0 for a symmetric blob
  const double half_extent = 0.5 * std::max(box.width, box.height);
  det.asymmetry_px = 0.5 * unmatched * half_extent;

  // 5. Confidence: enough pixels, symmetric, and the marker's colour clearly present.
  const double marker_chroma = rgb.maxCoeff() - rgb.minCoeff();
  const double size = std::min(1.0, best_area / (4.0 * o_.min_area_px));
  const double shape = std::max(0.0, 1.0 - 0.5 * det.asymmetry_px / o_.max_asymmetry_px);
  const double contrast = std::min(1.0, peak / (0.8 * marker_chroma));
  det.confidence = size * shape * contrast;
  det.pixel = to_centred(camera_, {origin.x + roi.x + m.cx, origin.y + roi.y + m.cy});
  if (det.asymmetry_px > o_.max_asymmetry_px) {
    det.miss = MarkerMiss::kAsymmetric;
    return det;
  }
  if (det.confidence < o_.min_confidence) {
    det.miss = MarkerMiss::kLowConfidence;
    return det;
  }
  det.seen = true;
  det.miss = MarkerMiss::kNone;
  return det;
}

}  // namespace engarde
