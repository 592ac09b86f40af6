// pcl_describe: PCL 1.13's own normals, PFH, FPFH, SHOT, VFH and CVFH of one PCD cloud, as JSON.
//
// The reference that bench/depth_descriptors.py compares the numpy descriptors of fd_active_recog/depth/ with
// (built and run by bench/pcl_reference.py). Every point of the cloud is described (no keypoints), with
// pcl::search::KdTree and the single-threaded (non-OMP) estimators.
//
//   pcl_describe --descriptor pfh|fpfh|shot|vfh|cvfh|normals [--normal-radius R] [--feature-radius R]
//                [--viewpoint X Y Z] [--use-given-normals] [--repeat N] [--cvfh-eps-angle A]
//                [--cvfh-curvature C] [--cvfh-cluster-tolerance T] [--cvfh-min-points M]
//                [--cvfh-radius-normals R] [--verbose] IN.pcd OUT.json
//
// JSON: descriptor, points, histograms (one row per point; one per cluster for CVFH, one for VFH; NaN as null),
// normals and curvature used, timings_ms (median over repeats), parameters (CVFH's PCL defaults included).

#include <pcl/PCLPointCloud2.h>
#include <pcl/common/io.h>
#include <pcl/console/print.h>
#include <pcl/conversions.h>
#include <pcl/features/cvfh.h>
#include <pcl/features/fpfh.h>
#include <pcl/features/normal_3d.h>
#include <pcl/features/pfh.h>
#include <pcl/features/shot.h>
#include <pcl/features/vfh.h>
#include <pcl/io/pcd_io.h>
#include <pcl/pcl_config.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using Normals = pcl::PointCloud<pcl::Normal>;
using Tree = pcl::search::KdTree<pcl::PointXYZ>;

// PCL 1.13.0's CVFHEstimation defaults (cvfh.h constructor; the members are private, so they are copied here).
// PCL keeps them as float (0.03f is 0.0299999993...); written to the JSON as the decimals PCL's source has.
constexpr double kCvfhLeafSize = 0.005;
constexpr double kCvfhEpsAngle = 0.125;
constexpr double kCvfhCurvature = 0.03;
constexpr double kCvfhClusterTolerance = kCvfhLeafSize * 3;
constexpr long kCvfhMinPoints = 50;
constexpr double kCvfhRadiusNormals = kCvfhLeafSize * 3;

struct Options {
  std::string descriptor;
  std::optional<double> normal_radius, feature_radius;
  float viewpoint[3] = {0, 0, 0};
  bool use_given_normals = false;
  bool verbose = false;
  int repeat = 1;
  std::optional<double> cvfh_eps_angle, cvfh_curvature, cvfh_cluster_tolerance, cvfh_radius_normals;
  std::optional<long> cvfh_min_points;
  std::string in, out;
};

[[noreturn]] void fail(const std::string &message) {
  std::cerr << "pcl_describe: error: " << message << std::endl;
  std::exit(2);
}

double parse_number(const std::string &flag, const char *text) {
  char *end = nullptr;
  const double v = std::strtod(text, &end);
  if (end == text || *end != '\0' || !std::isfinite(v)) fail(flag + " expects a number, got '" + text + "'");
  return v;
}

Options parse(int argc, char **argv) {
  Options o;
  std::vector<std::string> positional;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](int k = 0) -> const char * {
      if (i + 1 + k >= argc) fail(a + " expects a value");
      return argv[i + 1 + k];
    };
    auto positive = [&]() {
      const double v = parse_number(a, value());
      if (v <= 0) fail(a + " must be > 0");
      ++i;
      return v;
    };
    if (a == "--descriptor") { o.descriptor = value(); ++i; }
    else if (a == "--normal-radius") o.normal_radius = positive();
    else if (a == "--feature-radius") o.feature_radius = positive();
    else if (a == "--viewpoint") {
      for (int k = 0; k < 3; ++k) o.viewpoint[k] = static_cast<float>(parse_number(a, value(k)));
      i += 3;
    }
    else if (a == "--use-given-normals") o.use_given_normals = true;
    else if (a == "--verbose") o.verbose = true;
    else if (a == "--repeat") {
      const double v = parse_number(a, value());
      if (v < 1 || v != std::floor(v)) fail("--repeat must be an integer >= 1");
      o.repeat = static_cast<int>(v);
      ++i;
    }
    else if (a == "--cvfh-eps-angle") o.cvfh_eps_angle = positive();
    else if (a == "--cvfh-curvature") o.cvfh_curvature = positive();
    else if (a == "--cvfh-cluster-tolerance") o.cvfh_cluster_tolerance = positive();
    else if (a == "--cvfh-radius-normals") o.cvfh_radius_normals = positive();
    else if (a == "--cvfh-min-points") {
      const double v = parse_number(a, value());
      if (v < 1 || v != std::floor(v)) fail("--cvfh-min-points must be an integer >= 1");
      o.cvfh_min_points = static_cast<long>(v);
      ++i;
    }
    else if (a == "-h" || a == "--help") {
      std::cout << "usage: pcl_describe --descriptor pfh|fpfh|shot|vfh|cvfh|normals [--normal-radius R] "
                   "[--feature-radius R] [--viewpoint X Y Z] [--use-given-normals] [--repeat N] "
                   "[--cvfh-eps-angle A] [--cvfh-curvature C] [--cvfh-cluster-tolerance T] "
                   "[--cvfh-min-points M] [--cvfh-radius-normals R] [--verbose] IN.pcd OUT.json\n";
      std::exit(0);
    }
    else if (a.rfind("--", 0) == 0) fail("unknown option " + a);
    else positional.push_back(a);
  }
  if (positional.size() != 2) fail("expected IN.pcd OUT.json (got " + std::to_string(positional.size()) + " paths)");
  o.in = positional[0];
  o.out = positional[1];
  static const std::vector<std::string> known = {"pfh", "fpfh", "shot", "vfh", "cvfh", "normals"};
  if (std::find(known.begin(), known.end(), o.descriptor) == known.end())
    fail("--descriptor must be one of pfh fpfh shot vfh cvfh normals, got '" + o.descriptor + "'");
  if (!o.use_given_normals && !o.normal_radius) fail("--normal-radius is needed unless --use-given-normals");
  if ((o.descriptor == "pfh" || o.descriptor == "fpfh" || o.descriptor == "shot") && !o.feature_radius)
    fail("--feature-radius is needed for " + o.descriptor);
  const bool cvfh_option = o.cvfh_eps_angle || o.cvfh_curvature || o.cvfh_cluster_tolerance ||
                           o.cvfh_radius_normals || o.cvfh_min_points;
  if (o.feature_radius && (o.descriptor == "vfh" || o.descriptor == "cvfh" || o.descriptor == "normals"))
    fail("--feature-radius does not apply to --descriptor " + o.descriptor + " (it searches no neighbourhoods)");
  if (cvfh_option && o.descriptor != "cvfh") fail("--cvfh-* options only apply to --descriptor cvfh");
  return o;
}

// ---- JSON ---------------------------------------------------------------------------------------------------

std::string number(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

template <typename Row>
void write_rows(std::ostream &os, const std::vector<Row> &rows) {
  os << "[";
  for (std::size_t r = 0; r < rows.size(); ++r) {
    os << (r ? ",\n  [" : "\n  [");
    for (std::size_t c = 0; c < rows[r].size(); ++c) os << (c ? "," : "") << number(rows[r][c]);
    os << "]";
  }
  os << (rows.empty() ? "]" : "\n]");
}

std::string quoted(const std::string &s) {
  std::string out = "\"";
  for (char ch : s) {
    if (ch == '"' || ch == '\\') out += '\\';
    out += ch;
  }
  return out + "\"";
}

double median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Run `f` `repeat` times; the milliseconds each took.
std::vector<double> timed(int repeat, const std::function<void()> &f) {
  std::vector<double> ms;
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    const auto t1 = std::chrono::steady_clock::now();
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
  }
  return ms;
}

template <typename Signature, std::size_t N, typename Get>
std::vector<std::vector<float>> rows_of(const pcl::PointCloud<Signature> &out, Get get) {
  std::vector<std::vector<float>> rows;
  rows.reserve(out.size());
  for (const auto &s : out) {
    const float *h = get(s);
    rows.emplace_back(h, h + N);
  }
  return rows;
}

}  // namespace

int main(int argc, char **argv) {
  const Options o = parse(argc, argv);
  pcl::console::setVerbosityLevel(o.verbose ? pcl::console::L_DEBUG : pcl::console::L_ERROR);

  // ---- the cloud (x y z, and the file's normals and curvature where it has them)
  pcl::PCLPointCloud2 blob;
  if (pcl::io::loadPCDFile(o.in, blob) < 0) fail("cannot load " + o.in + " as a PCD file");
  bool has_normals = false, has_curvature = false;
  for (const auto &f : blob.fields) {
    has_normals |= f.name == "normal_x";
    has_curvature |= f.name == "curvature";
  }
  if (o.use_given_normals && !has_normals) fail(o.in + " has no normal_x normal_y normal_z fields (--use-given-normals)");
  pcl::PointCloud<pcl::PointNormal> loaded;
  {
    // Quieten fromPCLPointCloud2's warnings about fields the file lacks (normals, curvature).
    const auto level = pcl::console::getVerbosityLevel();
    pcl::console::setVerbosityLevel(pcl::console::L_ERROR);
    pcl::fromPCLPointCloud2(blob, loaded);
    pcl::console::setVerbosityLevel(level);
  }
  if (loaded.empty()) fail(o.in + " holds no points");
  Cloud::Ptr cloud(new Cloud);
  pcl::copyPointCloud(loaded, *cloud);
  // pcl::copyPointCloud keeps is_dense; recompute it, as estimators skip NaN checks on dense clouds.
  cloud->is_dense = std::all_of(cloud->begin(), cloud->end(), [](const pcl::PointXYZ &p) { return pcl::isFinite(p); });

  // ---- normals
  Normals::Ptr normals(new Normals);
  std::vector<double> normal_ms;
  if (o.use_given_normals) {
    pcl::copyPointCloud(loaded, *normals);
    if (!has_curvature)
      for (auto &n : *normals) n.curvature = 0.0f;
  } else {
    normal_ms = timed(o.repeat, [&]() {
      pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
      ne.setInputCloud(cloud);
      ne.setSearchMethod(Tree::Ptr(new Tree));
      ne.setRadiusSearch(*o.normal_radius);
      ne.setViewPoint(o.viewpoint[0], o.viewpoint[1], o.viewpoint[2]);
      ne.compute(*normals);
    });
  }
  normals->is_dense = std::all_of(normals->begin(), normals->end(), [](const pcl::Normal &n) {
    return std::isfinite(n.normal_x) && std::isfinite(n.normal_y) && std::isfinite(n.normal_z);
  });

  // ---- the descriptor
  std::vector<std::vector<float>> histograms;
  std::vector<double> descriptor_ms;
  std::ostringstream params;  // descriptor-specific entries of "parameters"
  std::ostringstream extra;   // descriptor-specific top-level entries
  const std::string &d = o.descriptor;
  if (d == "pfh") {
    pcl::PointCloud<pcl::PFHSignature125> out;
    descriptor_ms = timed(o.repeat, [&]() {
      pcl::PFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::PFHSignature125> est;
      est.setInputCloud(cloud);
      est.setInputNormals(normals);
      est.setSearchMethod(Tree::Ptr(new Tree));
      est.setRadiusSearch(*o.feature_radius);
      est.compute(out);
    });
    if (out.size() != cloud->size()) fail("PCL's PFHEstimation computed nothing (see its messages above)");
    histograms = rows_of<pcl::PFHSignature125, 125>(out, [](const auto &s) { return s.histogram; });
    params << ",\"bins\":125,\"nr_subdiv\":5,\"use_cache\":false";
  } else if (d == "fpfh") {
    pcl::PointCloud<pcl::FPFHSignature33> out;
    descriptor_ms = timed(o.repeat, [&]() {
      pcl::FPFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::FPFHSignature33> est;
      est.setInputCloud(cloud);
      est.setInputNormals(normals);
      est.setSearchMethod(Tree::Ptr(new Tree));
      est.setRadiusSearch(*o.feature_radius);
      est.compute(out);
    });
    if (out.size() != cloud->size()) fail("PCL's FPFHEstimation computed nothing (see its messages above)");
    histograms = rows_of<pcl::FPFHSignature33, 33>(out, [](const auto &s) { return s.histogram; });
    params << ",\"bins\":33,\"nr_bins_f\":[11,11,11]";
  } else if (d == "shot") {
    pcl::PointCloud<pcl::SHOT352> out;
    descriptor_ms = timed(o.repeat, [&]() {
      pcl::SHOTEstimation<pcl::PointXYZ, pcl::Normal, pcl::SHOT352> est;
      est.setInputCloud(cloud);
      est.setInputNormals(normals);
      est.setSearchMethod(Tree::Ptr(new Tree));
      est.setRadiusSearch(*o.feature_radius);
      est.compute(out);
    });
    if (out.size() != cloud->size()) fail("PCL's SHOTEstimation computed nothing (see its messages above)");
    histograms = rows_of<pcl::SHOT352, 352>(out, [](const auto &s) { return s.descriptor; });
    std::vector<std::vector<float>> frames = rows_of<pcl::SHOT352, 9>(out, [](const auto &s) { return s.rf; });
    params << ",\"bins\":352,\"lrf_radius\":" << number(*o.feature_radius);
    extra << ",\n\"lrf\":";
    write_rows(extra, frames);
  } else if (d == "vfh") {
    pcl::PointCloud<pcl::VFHSignature308> out;
    descriptor_ms = timed(o.repeat, [&]() {
      pcl::VFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::VFHSignature308> est;
      est.setInputCloud(cloud);
      est.setInputNormals(normals);
      est.setSearchMethod(Tree::Ptr(new Tree));
      // No search radius: VFH searches no neighbours (its initCompute sets k = 1 for the unused tree).
      est.setViewPoint(o.viewpoint[0], o.viewpoint[1], o.viewpoint[2]);
      est.compute(out);
    });
    if (out.empty()) fail("PCL's VFHEstimation computed nothing (see its messages above)");
    histograms = rows_of<pcl::VFHSignature308, 308>(out, [](const auto &s) { return s.histogram; });
    params << ",\"bins\":308,\"layout\":[45,45,45,45,128],\"normalize_bins\":true,\"normalize_distances\":false,"
              "\"size_component\":false";
  } else if (d == "cvfh") {
    pcl::PointCloud<pcl::VFHSignature308> out;
    std::vector<Eigen::Vector3f, Eigen::aligned_allocator<Eigen::Vector3f>> centroids, dominant_normals;
    descriptor_ms = timed(o.repeat, [&]() {
      // A fresh estimator each time: CVFHEstimation::compute never clears its dominant normals, so a second
      // compute() on the same object reads past its centroids.
      pcl::CVFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::VFHSignature308> est;
      est.setInputCloud(cloud);
      est.setInputNormals(normals);
      est.setSearchMethod(Tree::Ptr(new Tree));
      // No search radius: CVFH's constructor sets k = 1 (it searches with its own radii), and a radius as well
      // makes compute() fail ("Both radius and K defined").
      est.setViewPoint(o.viewpoint[0], o.viewpoint[1], o.viewpoint[2]);
      if (o.cvfh_eps_angle) est.setEPSAngleThreshold(static_cast<float>(*o.cvfh_eps_angle));
      if (o.cvfh_curvature) est.setCurvatureThreshold(static_cast<float>(*o.cvfh_curvature));
      if (o.cvfh_cluster_tolerance) est.setClusterTolerance(static_cast<float>(*o.cvfh_cluster_tolerance));
      if (o.cvfh_min_points) est.setMinPoints(static_cast<std::size_t>(*o.cvfh_min_points));
      if (o.cvfh_radius_normals) est.setRadiusNormals(static_cast<float>(*o.cvfh_radius_normals));
      est.compute(out);
      centroids.clear();
      dominant_normals.clear();
      est.getCentroidClusters(centroids);
      est.getCentroidNormalClusters(dominant_normals);
    });
    if (out.empty()) fail("PCL's CVFHEstimation computed nothing (see its messages above)");
    histograms = rows_of<pcl::VFHSignature308, 308>(out, [](const auto &s) { return s.histogram; });
    auto given = [](const auto &opt) { return opt ? "false" : "true"; };
    params << ",\"bins\":308,\"layout\":[45,45,45,45,128]"
           << ",\"eps_angle\":" << number(o.cvfh_eps_angle.value_or(kCvfhEpsAngle))
           << ",\"curvature_threshold\":" << number(o.cvfh_curvature.value_or(kCvfhCurvature))
           << ",\"cluster_tolerance\":" << number(o.cvfh_cluster_tolerance.value_or(kCvfhClusterTolerance))
           << ",\"min_points\":" << o.cvfh_min_points.value_or(kCvfhMinPoints)
           << ",\"radius_normals\":" << number(o.cvfh_radius_normals.value_or(kCvfhRadiusNormals))
           << ",\"leaf_size\":" << number(kCvfhLeafSize) << ",\"normalize_bins\":false"
           << ",\"vfh_normalize_distances\":true,\"vfh_size_component\":true"
           << ",\"pcl_defaults_used\":{\"eps_angle\":" << given(o.cvfh_eps_angle)
           << ",\"curvature_threshold\":" << given(o.cvfh_curvature)
           << ",\"cluster_tolerance\":" << given(o.cvfh_cluster_tolerance)
           << ",\"min_points\":" << given(o.cvfh_min_points)
           << ",\"radius_normals\":" << given(o.cvfh_radius_normals) << "}";
    // Without a cluster PCL falls back to one VFH-like signature of the whole cloud and reports its centroid only.
    std::vector<std::vector<float>> c_rows, n_rows;
    for (const auto &c : centroids) c_rows.push_back({c[0], c[1], c[2]});
    for (const auto &n : dominant_normals) n_rows.push_back({n[0], n[1], n[2]});
    extra << ",\n\"cvfh_centroids\":";
    write_rows(extra, c_rows);
    extra << ",\n\"cvfh_dominant_normals\":";
    write_rows(extra, n_rows);
  }

  std::size_t nan_rows = 0;
  for (const auto &h : histograms)
    nan_rows += std::any_of(h.begin(), h.end(), [](float v) { return !std::isfinite(v); });
  std::vector<std::vector<float>> normal_rows, curvature_rows;
  for (const auto &n : *normals) normal_rows.push_back({n.normal_x, n.normal_y, n.normal_z});
  std::vector<float> curvature;
  for (const auto &n : *normals) curvature.push_back(n.curvature);

  std::ofstream os(o.out);
  if (!os) fail("cannot write " + o.out);
  os << "{\"descriptor\":" << quoted(d) << ",\"points\":" << cloud->size()
     << ",\"pcl_version\":" << quoted(PCL_VERSION_PRETTY) << ",\"nan_rows\":" << nan_rows
     << ",\n\"timings_ms\":{\"normals\":" << number(median(normal_ms))
     << ",\"descriptor\":" << number(median(descriptor_ms)) << ",\"repeat\":" << o.repeat << "}"
     << ",\n\"parameters\":{\"normal_radius\":" << (o.normal_radius ? number(*o.normal_radius) : "null")
     << ",\"feature_radius\":" << (o.feature_radius ? number(*o.feature_radius) : "null")
     << ",\"viewpoint\":[" << number(o.viewpoint[0]) << "," << number(o.viewpoint[1]) << ","
     << number(o.viewpoint[2]) << "]"
     << ",\"use_given_normals\":" << (o.use_given_normals ? "true" : "false")
     << ",\"given_curvature\":" << (o.use_given_normals ? (has_curvature ? "true" : "false") : "null")
     << ",\"search\":\"pcl::search::KdTree\"" << params.str() << "}"
     << ",\n\"histograms\":";
  write_rows(os, histograms);
  os << ",\n\"normals\":";
  write_rows(os, normal_rows);
  os << ",\n\"curvature\":[";
  for (std::size_t i = 0; i < curvature.size(); ++i) os << (i ? "," : "") << number(curvature[i]);
  os << "]" << extra.str() << "}\n";
  os.close();
  if (!os) fail("cannot write " + o.out);
  return 0;
}
