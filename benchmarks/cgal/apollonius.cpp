// Peer benchmark for `gdmesh partition`: CGAL's Apollonius_graph_2, the exact
// additively weighted Delaunay graph (dual of the Apollonius / additively
// weighted Voronoi diagram) of a set of discs.
//
// CGAL is only a benchmark peer here, never a dependency of gdmesh.
//
// Usage:
//   apollonius IN.csv [OUT.txt] [--hierarchy] [--traits=ring|sqrt]
//                     [--order=spatial|hilbert|input] [--validate] [--stats]
//
// IN.csv   header line `x,y,r`, then one disc per row; blank lines and lines
//          starting with '#' are skipped.
// OUT.txt  optional: one line `i j k` per finite face (= generalized Voronoi
//          vertex): 0-based input row indices of its three sites, in CCW order
//          (CGAL's face->vertex(0..2) order), rotated so the smallest index
//          comes first (a rotation keeps the orientation).
//
// Prints one JSON line to stdout:
//   n              number of discs read
//   read_s         wall time to read and parse the CSV
//   sort_s         wall time of the spatial sort of the centres
//   build_s        wall time of the insertions (the Apollonius graph itself;
//                  sort_s is NOT included, add it for "sort+build")
//   build_cpu_s    process CPU time of the insertions (close to build_s on an
//                  idle machine; the better figure on a shared one)
//   vertices       number of sites that are vertices of the graph (n - hidden)
//   hidden         number of hidden sites (a disc contained in another one);
//                  0 for non-overlapping discs
//   finite_faces   faces with three finite vertices = finite generalized
//                  Voronoi vertices (what gdmesh calls triangle_sites in hull
//                  mode)
//   edges          finite edges = Delaunay-graph edges between two real sites
//                  (CGAL's finite_edges range); edges to the infinite vertex
//                  are NOT included, they are counted in infinite_edges
//   infinite_edges edges from the infinite vertex = number of infinite faces
//                  = number of arcs of the convex hull of the discs
//   multi_pairs    (--stats, else -1) number of site pairs joined by more
//                  than one finite edge (two Voronoi cells sharing two
//                  separate bisector pieces; possible in Apollonius graphs,
//                  not in ordinary Delaunay)
//   dup_triples    (--stats, else -1) number of finite faces whose vertex set
//                  {i,j,k} equals that of another finite face
//   valid          result of ag.is_valid() if --validate, else null
//   ...            plus the configuration (traits, hierarchy, order) and
//                  post_s (wall time of counting/writing after the build),
//                  free_s (wall time of destroying the graph)
//
// Traits: Apollonius_graph_filtered_traits_2, i.e. exact predicates by
// filtering (interval arithmetic first, then an exact MP_Float kernel).
// This is what the CGAL manual uses for its examples.  NOTE:
// Apollonius_graph_traits_2<Epick> is NOT exact: the AG predicates are
// evaluated directly in the kernel's number type (double for Epick); Epick's
// filtering only covers the kernel's own predicates, not the AG ones.
//   --traits=ring  (default) filter and exact stage both use ring operations
//                  (CGAL's default Method_tag, Integral_domain_without_division)
//   --traits=sqrt  filter with Field_with_sqrt_tag, exact stage with ring ops
//                  (the setup of CGAL's ag2_hierarchy example)
// --hierarchy uses Apollonius_graph_hierarchy_2 (point location via a
// hierarchy, ignores insertion hints); default is the plain
// Apollonius_graph_2, sites inserted in spatially sorted order, each with the
// previously inserted vertex as hint.
// --order=spatial (default: CGAL::spatial_sort, Hilbert order with BRIO
// rounds), hilbert (CGAL::hilbert_sort, no BRIO) or input (file order).
// --validate runs ag.is_valid() after the build (not timed in build_s).
// --stats computes multi_pairs and dup_triples (hash maps; not in build_s).
//
// Single thread.  Build: see build.sh.

#include <CGAL/Simple_cartesian.h>
#include <CGAL/MP_Float.h>
#include <CGAL/Apollonius_graph_2.h>
#include <CGAL/Apollonius_graph_hierarchy_2.h>
#include <CGAL/Apollonius_graph_filtered_traits_2.h>
#include <CGAL/Apollonius_graph_vertex_base_2.h>
#include <CGAL/Apollonius_graph_hierarchy_vertex_base_2.h>
#include <CGAL/Triangulation_data_structure_2.h>
#include <CGAL/Triangulation_face_base_2.h>
#include <CGAL/spatial_sort.h>
#include <CGAL/hilbert_sort.h>
#include <CGAL/Spatial_sort_traits_adapter_2.h>
#include <CGAL/property_map.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <ctime>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <cstring>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

namespace {

typedef CGAL::Simple_cartesian<double> CK;

typedef CGAL::Apollonius_graph_filtered_traits_2<CK> Traits_ring;
typedef CGAL::Apollonius_graph_filtered_traits_2<
    CK, CGAL::Field_with_sqrt_tag, CGAL::Simple_cartesian<CGAL::MP_Float>,
    CGAL::Integral_domain_without_division_tag>
    Traits_sqrt;

// Vertex base that also stores the input row index of its site.  (The site
// type has no info field; keeping the index in the vertex avoids a hash map
// from (x, y, r) back to the row.)
template <class Gt, class Vb = CGAL::Triangulation_ds_vertex_base_2<>>
class Vertex_with_index : public CGAL::Apollonius_graph_vertex_base_2<Gt, true, Vb> {
  typedef CGAL::Apollonius_graph_vertex_base_2<Gt, true, Vb> Base;

 public:
  typedef typename Base::Site_2 Site_2;
  typedef typename Base::Face_handle Face_handle;
  template <typename TDS2>
  struct Rebind_TDS {
    typedef typename Vb::template Rebind_TDS<TDS2>::Other Vb2;
    typedef Vertex_with_index<Gt, Vb2> Other;
  };
  Vertex_with_index() : Base() {}
  Vertex_with_index(const Site_2& p) : Base(p) {}
  Vertex_with_index(const Site_2& p, Face_handle f) : Base(p, f) {}
  std::int64_t index = -1;
};

template <class Gt>
using Plain_AG = CGAL::Apollonius_graph_2<
    Gt, CGAL::Triangulation_data_structure_2<Vertex_with_index<Gt>,
                                             CGAL::Triangulation_face_base_2<Gt>>>;

template <class Gt>
using Hier_AG = CGAL::Apollonius_graph_hierarchy_2<
    Gt, CGAL::Triangulation_data_structure_2<
            CGAL::Apollonius_graph_hierarchy_vertex_base_2<Vertex_with_index<Gt>>,
            CGAL::Triangulation_face_base_2<Gt>>>;

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}
// CPU time of this process (single thread, so ~ wall time on an idle
// machine; less sensitive to other load on a shared machine)
double cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

[[noreturn]] void die(const std::string& msg, int code = 2) {
  std::fprintf(stderr, "apollonius: %s\n", msg.c_str());
  std::exit(code);
}

struct Discs {
  std::vector<double> x, y, r;
};

// Whole-file read + strtod; errors name the line.
Discs read_csv(const char* path) {
  std::FILE* f = std::fopen(path, "rb");
  if (!f) die(std::string("cannot open ") + path + ": " + std::strerror(errno));
  std::string buf;
  {
    std::fseek(f, 0, SEEK_END);
    long sz = std::ftell(f);
    std::fseek(f, 0, SEEK_SET);
    if (sz < 0) die(std::string("cannot size ") + path);
    buf.resize(static_cast<size_t>(sz));
    if (sz > 0 && std::fread(&buf[0], 1, buf.size(), f) != buf.size())
      die(std::string("short read on ") + path);
    std::fclose(f);
  }
  Discs d;
  size_t est = static_cast<size_t>(std::count(buf.begin(), buf.end(), '\n')) + 1;
  d.x.reserve(est);
  d.y.reserve(est);
  d.r.reserve(est);

  const char* p = buf.c_str();
  const char* end = p + buf.size();
  long lineno = 0;
  bool header_seen = false;
  while (p < end) {
    const char* eol = static_cast<const char*>(std::memchr(p, '\n', end - p));
    if (!eol) eol = end;
    ++lineno;
    const char* s = p;
    while (s < eol && (*s == ' ' || *s == '\t' || *s == '\r')) ++s;
    if (s == eol || *s == '#') {
      p = eol + 1;
      continue;
    }
    if (!header_seen) {
      header_seen = true;
      std::string h(s, eol);
      h.erase(std::remove_if(h.begin(), h.end(),
                             [](char c) { return c == ' ' || c == '\t' || c == '\r'; }),
              h.end());
      if (h != "x,y,r")
        die(std::string(path) + ":" + std::to_string(lineno) +
            ": expected header `x,y,r`, got `" + std::string(s, eol) + "`");
      p = eol + 1;
      continue;
    }
    double v[3];
    const char* q = s;
    for (int k = 0; k < 3; ++k) {
      char* qe;
      errno = 0;
      v[k] = std::strtod(q, &qe);
      if (qe == q || errno == ERANGE)
        die(std::string(path) + ":" + std::to_string(lineno) + ": bad number in field " +
            std::to_string(k + 1));
      q = qe;
      while (q < eol && (*q == ' ' || *q == '\t')) ++q;
      if (k < 2) {
        if (q >= eol || *q != ',')
          die(std::string(path) + ":" + std::to_string(lineno) + ": expected 3 fields x,y,r");
        ++q;
      }
    }
    while (q < eol && (*q == ' ' || *q == '\t' || *q == '\r')) ++q;
    if (q != eol)
      die(std::string(path) + ":" + std::to_string(lineno) + ": trailing characters");
    if (!(v[2] > 0.0) || !std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]))
      die(std::string(path) + ":" + std::to_string(lineno) +
          ": need finite x, y and radius r > 0");
    d.x.push_back(v[0]);
    d.y.push_back(v[1]);
    d.r.push_back(v[2]);
    p = eol + 1;
  }
  if (!header_seen) die(std::string(path) + ": empty file (no `x,y,r` header)");
  return d;
}

struct Options {
  const char* in = nullptr;
  const char* out = nullptr;
  bool hierarchy = false;
  std::string traits = "ring";
  std::string order = "spatial";
  bool validate = false;
  bool stats = false;
};

inline std::uint64_t pair_key(std::int64_t a, std::int64_t b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint64_t>(b);
}

struct Triple_hash {
  size_t operator()(const std::array<std::int64_t, 3>& t) const {
    std::uint64_t h = static_cast<std::uint64_t>(t[0]) * 0x9E3779B97F4A7C15ULL;
    h ^= static_cast<std::uint64_t>(t[1]) + 0x632BE59BD9B4E019ULL + (h << 6) + (h >> 2);
    h ^= static_cast<std::uint64_t>(t[2]) + 0x94D049BB133111EBULL + (h << 6) + (h >> 2);
    return static_cast<size_t>(h);
  }
};

template <class AG>
int run(const Options& opt) {
  typedef typename AG::Geom_traits Gt;
  typedef typename Gt::Site_2 Site_2;
  typedef typename Gt::Point_2 Point_2;
  typedef typename AG::Vertex_handle Vertex_handle;

  auto t0 = Clock::now();
  Discs d = read_csv(opt.in);
  double read_s = seconds_since(t0);
  const size_t n = d.x.size();
  if (n >= (size_t(1) << 31)) die("too many discs");

  // Sort the input indices along a space-filling curve of the centres.
  t0 = Clock::now();
  std::vector<CK::Point_2> centres;
  centres.reserve(n);
  for (size_t i = 0; i < n; ++i) centres.emplace_back(d.x[i], d.y[i]);
  std::vector<std::size_t> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = i;
  typedef CGAL::Spatial_sort_traits_adapter_2<
      CK, CGAL::Pointer_property_map<CK::Point_2>::type>
      Sort_traits;
  Sort_traits sort_traits(CGAL::make_property_map(centres));
  if (opt.order == "spatial")  // Hilbert order with BRIO rounds (as CGAL's triangulations)
    CGAL::spatial_sort(order.begin(), order.end(), sort_traits);
  else if (opt.order == "hilbert")  // plain Hilbert order
    CGAL::hilbert_sort(order.begin(), order.end(), sort_traits);
  else if (opt.order != "input")
    die("--order must be spatial, hilbert or input");
  std::vector<CK::Point_2>().swap(centres);
  double sort_s = seconds_since(t0);

  // Build.
  t0 = Clock::now();
  const double c0 = cpu_seconds();
  AG* agp = new AG;  // on the heap so its teardown can be timed apart
  AG& ag = *agp;
  Vertex_handle hint;
  for (size_t k = 0; k < n; ++k) {
    const std::size_t i = order[k];
    Site_2 s(Point_2(d.x[i], d.y[i]), d.r[i]);
    Vertex_handle v = hint == Vertex_handle() ? ag.insert(s) : ag.insert(s, hint);
    if (v == Vertex_handle()) {
      // site is hidden (inside another disc): counted below
    } else {
      v->index = static_cast<std::int64_t>(i);
      hint = v;
    }
  }
  double build_s = seconds_since(t0);
  double build_cpu_s = cpu_seconds() - c0;

  // Count (not part of the build time).
  t0 = Clock::now();
  size_t vertices = ag.number_of_vertices();
  size_t hidden = 0;
  bool unindexed = false;
  for (auto v = ag.finite_vertices_begin(); v != ag.finite_vertices_end(); ++v) {
    hidden += v->number_of_hidden_sites();
    if (v->index < 0) unindexed = true;
  }
  if (unindexed)
    die("internal: a vertex without input index (duplicate discs?)", 1);

  size_t finite_faces = 0;
  std::vector<std::array<std::int64_t, 3>> tri;
  tri.reserve(2 * n + 8);
  for (auto f = ag.finite_faces_begin(); f != ag.finite_faces_end(); ++f) {
    std::array<std::int64_t, 3> t = {f->vertex(0)->index, f->vertex(1)->index,
                                     f->vertex(2)->index};
    // rotate so the smallest index is first (keeps CCW orientation)
    int m = (t[0] < t[1]) ? (t[0] < t[2] ? 0 : 2) : (t[1] < t[2] ? 1 : 2);
    std::rotate(t.begin(), t.begin() + m, t.end());
    tri.push_back(t);
    ++finite_faces;
  }

  size_t edges = 0;
  for (auto e = ag.finite_edges_begin(); e != ag.finite_edges_end(); ++e) ++edges;
  long long multi_pairs = -1;  // -1: not computed (needs --stats)
  if (opt.stats) {
    multi_pairs = 0;
    std::unordered_map<std::uint64_t, std::uint32_t> pairs;
    pairs.reserve(3 * n + 8);
    for (auto e = ag.finite_edges_begin(); e != ag.finite_edges_end(); ++e) {
      auto f = e->first;
      int i = e->second;
      std::int64_t a = f->vertex((i + 2) % 3)->index, b = f->vertex((i + 1) % 3)->index;
      if (++pairs[pair_key(a, b)] == 2) ++multi_pairs;
    }
  }
  size_t infinite_edges = 0;
  if (ag.dimension() >= 1) {
    auto c = ag.incident_edges(ag.infinite_vertex()), done = c;
    if (c != 0) do {
        ++infinite_edges;
      } while (++c != done);
  }

  long long dup_triples = -1;
  if (opt.stats) {
    dup_triples = 0;
    std::unordered_set<std::array<std::int64_t, 3>, Triple_hash> seen;
    seen.reserve(tri.size() + 8);
    for (auto t : tri) {
      std::sort(t.begin(), t.end());
      if (!seen.insert(t).second) ++dup_triples;
    }
  }

  if (opt.out) {
    std::FILE* fo = std::fopen(opt.out, "wb");
    if (!fo) die(std::string("cannot write ") + opt.out + ": " + std::strerror(errno), 1);
    std::string line;
    for (const auto& t : tri) {
      char b[80];
      int len = std::snprintf(b, sizeof b, "%lld %lld %lld\n", (long long)t[0],
                              (long long)t[1], (long long)t[2]);
      line.append(b, len);
      if (line.size() > (1 << 20)) {
        std::fwrite(line.data(), 1, line.size(), fo);
        line.clear();
      }
    }
    std::fwrite(line.data(), 1, line.size(), fo);
    if (std::fclose(fo) != 0) die(std::string("error writing ") + opt.out, 1);
  }
  double post_s = seconds_since(t0);

  std::string valid = "null";
  double validate_s = 0.0;
  if (opt.validate) {
    t0 = Clock::now();
    valid = ag.is_valid(false, 1) ? "true" : "false";
    validate_s = seconds_since(t0);
  }

  t0 = Clock::now();
  delete agp;
  double free_s = seconds_since(t0);

  std::printf(
      "{\"n\": %zu, \"read_s\": %.6f, \"sort_s\": %.6f, \"build_s\": %.6f, \"build_cpu_s\": %.6f, "
      "\"finite_faces\": %zu, \"edges\": %zu, \"hidden\": %zu, "
      "\"vertices\": %zu, \"infinite_edges\": %zu, \"multi_pairs\": %lld, "
      "\"dup_triples\": %lld, \"post_s\": %.6f, \"free_s\": %.6f, \"valid\": %s, \"validate_s\": %.6f, "
      "\"traits\": \"filtered-%s\", \"hierarchy\": %s, \"order\": \"%s\", "
      "\"cgal\": \"%s\"}\n",
      n, read_s, sort_s, build_s, build_cpu_s, finite_faces, edges, hidden, vertices, infinite_edges,
      multi_pairs, dup_triples, post_s, free_s, valid.c_str(), validate_s, opt.traits.c_str(),
      opt.hierarchy ? "true" : "false", opt.order.c_str(), CGAL_VERSION_STR);
  return (opt.validate && valid != "true") ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  std::vector<const char*> pos;
  for (int a = 1; a < argc; ++a) {
    std::string s = argv[a];
    if (s == "--hierarchy")
      opt.hierarchy = true;
    else if (s == "--validate")
      opt.validate = true;
    else if (s == "--stats")
      opt.stats = true;
    else if (s.rfind("--traits=", 0) == 0)
      opt.traits = s.substr(9);
    else if (s.rfind("--order=", 0) == 0)
      opt.order = s.substr(8);
    else if (s == "-h" || s == "--help") {
      std::printf(
          "usage: apollonius IN.csv [OUT.txt] [--hierarchy] [--traits=ring|sqrt]\n"
          "                  [--order=spatial|hilbert|input] [--validate] [--stats]\n");
      return 0;
    } else if (s.size() > 1 && s[0] == '-')
      die("unknown option " + s);
    else
      pos.push_back(argv[a]);
  }
  if (pos.empty() || pos.size() > 2) die("usage: apollonius IN.csv [OUT.txt] [options]");
  opt.in = pos[0];
  if (pos.size() == 2) opt.out = pos[1];

  if (opt.traits == "ring")
    return opt.hierarchy ? run<Hier_AG<Traits_ring>>(opt) : run<Plain_AG<Traits_ring>>(opt);
  if (opt.traits == "sqrt")
    return opt.hierarchy ? run<Hier_AG<Traits_sqrt>>(opt) : run<Plain_AG<Traits_sqrt>>(opt);
  die("--traits must be ring or sqrt");
}
