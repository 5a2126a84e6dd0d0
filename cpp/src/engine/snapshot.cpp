#include "primctl/engine/snapshot.hpp"

#include <cmath>
#include <cstring>
#include <limits>

#include "primctl/common/error.hpp"

namespace primctl::engine {

namespace {

constexpr char kMagic[8] = {'P', 'R', 'I', 'M', 'S', 'N', 'A', 'P'};
constexpr std::int64_t kVersion = 1;

class Writer {
public:
    void raw(const void* p, size_t n) {
        const auto* b = static_cast<const std::uint8_t*>(p);
        bytes.insert(bytes.end(), b, b + n);
    }
    void i64(std::int64_t v) { raw(&v, sizeof v); }
    void f64(double v) { raw(&v, sizeof v); }
    template <typename M>
    void matrix(const M& m) {
        i64(m.rows());
        i64(m.cols());
        for (Index r = 0; r < m.rows(); ++r)
            for (Index c = 0; c < m.cols(); ++c) f64(m(r, c));
    }
    void model(const hmm::GaussianHmm& h) {
        matrix(h.start);
        matrix(h.transition);
        matrix(h.means);
        matrix(h.variances);
    }
    std::vector<std::uint8_t> bytes;
};

// Reads what write_snapshot wrote, trusting nothing: the bytes may be damaged or made up (the controller
// reads what arrives on the bus, primd the file it is started from). Every count is checked against the bytes
// left before anything is allocated for it, every number that becomes an int or an index against its range.
class Reader {
public:
    Reader(const std::uint8_t* d, size_t n) : data(d), size(n) {}
    size_t left() const { return size - at; }
    void raw(void* p, size_t n) {
        require(n <= left(), "snapshot is truncated at byte ", at, " of ", size);
        std::memcpy(p, data + at, n);
        at += n;
    }
    std::int64_t i64() {
        std::int64_t v;
        raw(&v, sizeof v);
        return v;
    }
    double f64() {
        double v;
        raw(&v, sizeof v);
        return v;
    }
    // An integer field within [low, high].
    std::int64_t i64_in(const char* what, std::int64_t low, std::int64_t high) {
        const size_t where = at;
        const std::int64_t v = i64();
        require(v >= low && v <= high, "state snapshot: ", what, " = ", v, " at byte ", where, " is outside [", low,
                ", ", high, "]");
        return v;
    }
    int int_in(const char* what, std::int64_t low, std::int64_t high = std::numeric_limits<int>::max()) {
        return static_cast<int>(i64_in(what, low, high));
    }
    // A count of records each at least `min_bytes` long: no more than the bytes left could hold.
    size_t count(const char* what, size_t min_bytes) {
        const size_t where = at;
        const std::int64_t n = i64();
        require(n >= 0 && static_cast<std::uint64_t>(n) <= left() / min_bytes, "state snapshot: ", what, " count ", n,
                " at byte ", where, " cannot fit in the ", left(), " bytes left");
        return static_cast<size_t>(n);
    }
    // A double that must not be NaN (infinite distances are possible, NaN ones are damage).
    double number(const char* what) {
        const double v = f64();
        require(!std::isnan(v), "state snapshot: ", what, " is NaN");
        return v;
    }
    template <typename M>
    M matrix(const char* what) {
        const size_t where = at;
        const std::int64_t r = i64(), c = i64();
        const std::uint64_t cells = left() / sizeof(double);
        require(r >= 0 && c >= 0 && static_cast<std::uint64_t>(r) <= cells && static_cast<std::uint64_t>(c) <= cells &&
                    (c == 0 || static_cast<std::uint64_t>(r) <= cells / static_cast<std::uint64_t>(c)),
                "state snapshot: ", what, " at byte ", where, " is ", r, " x ", c, ", more than the ", left(),
                " bytes left hold");
        // A vector type takes one column only (Eigen would not check it in a release build).
        require(M::ColsAtCompileTime != 1 || c == 1, "state snapshot: ", what, " is ", r, " x ", c, ", not a column");
        M m(r, c);
        for (Index i = 0; i < r; ++i)
            for (Index j = 0; j < c; ++j) m(i, j) = f64();
        require(m.allFinite(), "state snapshot: ", what, " at byte ", where, " has values that are not finite");
        return m;
    }
    hmm::GaussianHmm model(const char* what) {
        hmm::GaussianHmm h;
        h.start = matrix<Vector>(what);
        h.transition = matrix<Matrix>(what);
        h.means = matrix<RowMatrix>(what);
        h.variances = matrix<RowMatrix>(what);
        h.validate();
        return h;
    }
    bool done() const { return at == size; }
    const std::uint8_t* data;
    size_t size;
    size_t at = 0;
};

// Smallest records (bytes), for the counts: an empty matrix is its two sizes.
constexpr size_t kMatrixBytes = 16;
constexpr size_t kModelBytes = 4 * kMatrixBytes;
constexpr size_t kExemplarBytes = 8 + kMatrixBytes + kModelBytes + 8;
constexpr size_t kNodeBytes = 8 * 4 + 8 + 8 * 2 + 8 * 2 + 8 * 3;
constexpr size_t kEdgeBytes = 8 * 3;

}  // namespace

std::vector<std::uint8_t> write_snapshot(const clustering::PrimitiveTree& tree, const graph::PrimitiveGraph& graph,
                                         int last_primitive, Index next_segment, SnapshotDelta& delta) {
    Writer w;
    w.raw(kMagic, sizeof kMagic);
    w.i64(kVersion);
    w.i64(tree.dimension());
    w.i64(last_primitive);
    w.i64(next_segment);
    // Exemplars first (those the changed nodes use and that were not written yet), then the nodes.
    std::vector<const clustering::Node*> changed;
    for (const clustering::Node& n : tree.nodes()) {
        const auto it = delta.written_revisions.find(n.id);
        if (it == delta.written_revisions.end() || it->second != n.revision) changed.push_back(&n);
    }
    std::vector<clustering::ExemplarPtr> fresh;
    for (const auto* n : changed)
        for (const auto* list : {&n->pool, &n->members})
            for (const auto& e : *list)
                if (delta.written_exemplars.insert(e->segment).second) fresh.push_back(e);
    w.i64(static_cast<std::int64_t>(fresh.size()));
    for (const auto& e : fresh) {
        w.i64(e->segment);
        w.matrix(e->data);
        w.model(e->model);
        w.f64(e->own_log_likelihood);
    }
    w.i64(static_cast<std::int64_t>(changed.size()));
    for (const auto* n : changed) {
        w.i64(n->id);
        w.i64(n->parent);
        w.i64(n->depth);
        w.i64(static_cast<std::int64_t>(n->children.size()));
        for (int c : n->children) w.i64(c);
        w.i64(n->has_model ? 1 : 0);
        if (n->has_model) w.model(n->model);
        w.f64(n->radius);
        w.f64(n->formation_cutoff);
        w.i64(n->placements);
        w.i64(n->revision);
        for (const auto* list : {&n->pool, &n->members}) {
            w.i64(static_cast<std::int64_t>(list->size()));
            for (const auto& e : *list) w.i64(e->segment);
        }
        w.i64(static_cast<std::int64_t>(n->distance_history.size()));
        for (double d : n->distance_history) w.f64(d);
        delta.written_revisions[n->id] = n->revision;
    }
    const auto edges = graph.edges();
    w.i64(static_cast<std::int64_t>(edges.size()));
    for (const auto& e : edges) {
        w.i64(e.from);
        w.i64(e.to);
        w.i64(e.count);
    }
    return std::move(w.bytes);
}

State read_snapshot(const std::uint8_t* data, size_t size, std::map<Index, clustering::ExemplarPtr>& exemplars) {
    constexpr std::int64_t kIndexMax = std::numeric_limits<Index>::max();
    Reader r(data, size);
    char magic[8];
    r.raw(magic, sizeof magic);
    require(std::memcmp(magic, kMagic, sizeof magic) == 0, "not a primctl state snapshot");
    const std::int64_t version = r.i64();
    require(version == kVersion, "state snapshot version ", version, ", this primctl reads ", kVersion);
    State s;
    s.dimension = r.int_in("dimension", -1);
    require(s.dimension != 0, "state snapshot: dimension 0 (-1 for an empty tree, else at least 1)");
    s.last_primitive = r.int_in("last primitive", -1);
    s.next_segment = r.i64_in("next segment", 0, kIndexMax);
    // The exemplars this snapshot brings are added to `exemplars` only once all of it has been read: a damaged
    // snapshot changes nothing.
    std::map<Index, clustering::ExemplarPtr> fresh;
    const size_t fresh_count = r.count("exemplar", kExemplarBytes);
    for (size_t k = 0; k < fresh_count; ++k) {
        auto e = std::make_shared<clustering::Exemplar>();
        e->segment = r.i64_in("exemplar segment", 0, kIndexMax);
        e->data = r.matrix<RowMatrix>("exemplar data");
        e->model = r.model("exemplar model");
        e->own_log_likelihood = r.number("exemplar log-likelihood");
        require(e->data.rows() >= 1 && e->data.cols() == s.dimension && e->model.dimension() == s.dimension,
                "state snapshot: exemplar ", e->segment, " has ", e->data.rows(), " x ", e->data.cols(),
                " data and a model of dimension ", e->model.dimension(), " in a tree of dimension ", s.dimension);
        fresh[e->segment] = e;
    }
    const size_t count = r.count("node", kNodeBytes);
    s.nodes.reserve(count);
    for (size_t k = 0; k < count; ++k) {
        clustering::Node n;
        n.id = r.int_in("node id", 0);
        n.parent = r.int_in("node parent", -1);
        n.depth = r.int_in("node depth", 0);
        const size_t children = r.count("child", 8);
        n.children.reserve(children);
        for (size_t c = 0; c < children; ++c) n.children.push_back(r.int_in("child id", 1));
        n.has_model = r.i64_in("has model", 0, 1) != 0;
        if (n.has_model) {
            n.model = r.model("node model");
            require(n.model.dimension() == s.dimension, "state snapshot: node ", n.id, " has a model of dimension ",
                    n.model.dimension(), " in a tree of dimension ", s.dimension);
        }
        n.radius = r.number("node radius");
        n.formation_cutoff = r.number("node formation cutoff");
        n.placements = r.i64_in("node placements", 0, kIndexMax);
        n.revision = r.i64_in("node revision", 0, kIndexMax);
        for (auto* list : {&n.pool, &n.members}) {
            const size_t m = r.count("exemplar reference", 8);
            list->reserve(m);
            for (size_t i = 0; i < m; ++i) {
                const Index segment = r.i64();
                auto it = fresh.find(segment);
                if (it == fresh.end()) {
                    it = exemplars.find(segment);
                    require(it != exemplars.end(), "state snapshot: node ", n.id, " refers to unknown exemplar ",
                            segment);
                }
                list->push_back(it->second);
            }
        }
        const size_t h = r.count("distance", 8);
        n.distance_history.reserve(h);
        for (size_t i = 0; i < h; ++i) n.distance_history.push_back(r.number("distance"));
        s.nodes.push_back(std::move(n));
    }
    const size_t edges = r.count("edge", kEdgeBytes);
    s.edges.reserve(edges);
    for (size_t k = 0; k < edges; ++k) {
        graph::Edge e;
        e.from = r.int_in("edge from", 0);
        e.to = r.int_in("edge to", 0);
        e.count = r.i64_in("edge count", 1, kIndexMax);
        s.edges.push_back(e);
    }
    require(r.done(), "state snapshot has ", size - r.at, " bytes after its end");
    for (auto& [segment, e] : fresh) exemplars[segment] = std::move(e);
    return s;
}

State SnapshotFollower::read(const std::uint8_t* data, size_t size) {
    State s = read_snapshot(data, size, exemplars_);
    for (const auto& n : s.nodes) {
        auto& list = held_[n.id];
        list.clear();
        for (const auto* l : {&n.pool, &n.members})
            for (const auto& e : *l) list.push_back(e->segment);
    }
    std::set<Index> referenced;
    for (const auto& [_, list] : held_) referenced.insert(list.begin(), list.end());
    for (auto it = exemplars_.begin(); it != exemplars_.end();)
        it = referenced.count(it->first) ? std::next(it) : exemplars_.erase(it);
    return s;
}

}  // namespace primctl::engine
