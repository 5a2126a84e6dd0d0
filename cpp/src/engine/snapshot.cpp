#include "primctl/engine/snapshot.hpp"

#include <cstring>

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

class Reader {
public:
    Reader(const std::uint8_t* d, size_t n) : data(d), size(n) {}
    void raw(void* p, size_t n) {
        require(at + n <= size, "snapshot is truncated at byte ", at, " of ", size);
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
    template <typename M>
    M matrix() {
        const std::int64_t r = i64(), c = i64();
        require(r >= 0 && c >= 0 && r * c <= std::int64_t(size / sizeof(double)), "snapshot has a damaged matrix (",
                r, " x ", c, ")");
        M m(r, c);
        for (Index i = 0; i < r; ++i)
            for (Index j = 0; j < c; ++j) m(i, j) = f64();
        return m;
    }
    hmm::GaussianHmm model() {
        hmm::GaussianHmm h;
        h.start = matrix<Matrix>();
        h.transition = matrix<Matrix>();
        h.means = matrix<RowMatrix>();
        h.variances = matrix<RowMatrix>();
        return h;
    }
    bool done() const { return at == size; }
    const std::uint8_t* data;
    size_t size;
    size_t at = 0;
};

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
    Reader r(data, size);
    char magic[8];
    r.raw(magic, sizeof magic);
    require(std::memcmp(magic, kMagic, sizeof magic) == 0, "not a primctl state snapshot");
    const std::int64_t version = r.i64();
    require(version == kVersion, "state snapshot version ", version, ", this primctl reads ", kVersion);
    State s;
    s.dimension = static_cast<int>(r.i64());
    s.last_primitive = static_cast<int>(r.i64());
    s.next_segment = r.i64();
    const std::int64_t fresh = r.i64();
    for (std::int64_t k = 0; k < fresh; ++k) {
        auto e = std::make_shared<clustering::Exemplar>();
        e->segment = r.i64();
        e->data = r.matrix<RowMatrix>();
        e->model = r.model();
        e->model.validate();
        e->own_log_likelihood = r.f64();
        exemplars[e->segment] = e;
    }
    const std::int64_t count = r.i64();
    for (std::int64_t k = 0; k < count; ++k) {
        clustering::Node n;
        n.id = static_cast<int>(r.i64());
        n.parent = static_cast<int>(r.i64());
        n.depth = static_cast<int>(r.i64());
        const std::int64_t children = r.i64();
        for (std::int64_t c = 0; c < children; ++c) n.children.push_back(static_cast<int>(r.i64()));
        n.has_model = r.i64() != 0;
        if (n.has_model) {
            n.model = r.model();
            n.model.validate();
        }
        n.radius = r.f64();
        n.formation_cutoff = r.f64();
        n.placements = r.i64();
        n.revision = r.i64();
        for (auto* list : {&n.pool, &n.members}) {
            const std::int64_t m = r.i64();
            for (std::int64_t i = 0; i < m; ++i) {
                const Index segment = r.i64();
                const auto it = exemplars.find(segment);
                require(it != exemplars.end(), "state snapshot: node ", n.id, " refers to unknown exemplar ", segment);
                list->push_back(it->second);
            }
        }
        const std::int64_t h = r.i64();
        for (std::int64_t i = 0; i < h; ++i) n.distance_history.push_back(r.f64());
        s.nodes.push_back(std::move(n));
    }
    const std::int64_t edges = r.i64();
    for (std::int64_t k = 0; k < edges; ++k) {
        graph::Edge e;
        e.from = static_cast<int>(r.i64());
        e.to = static_cast<int>(r.i64());
        e.count = r.i64();
        s.edges.push_back(e);
    }
    require(r.done(), "state snapshot has ", size - r.at, " bytes after its end");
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
