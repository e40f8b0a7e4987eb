//! The frame graph: each pass declares the resources it reads and writes; the frame
//! is compiled from the passes it needs, in registration order, checked against those
//! declarations. A pass that a frame skips keeps its own reason; a pass whose outputs
//! no later pass reads (down to the display image) is dropped, and says so.
//!
//! Resources are versioned by position: a pass that reads and writes the same resource
//! (a fog pass over the HDR image) reads the version the pass before it wrote, and the
//! renderer gives it a second texture to write ([`Renderer::add_pass`]).
//!
//! [`Renderer::add_pass`]: crate::render::Renderer::add_pass

mod dot;
pub mod pass;
pub mod pool;

pub use pass::{CustomPass, InsertPoint, PassContext};
pub use pool::{BindGroupCache, TexturePool};

use std::collections::BTreeSet;

/// A resource passes exchange, by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Resource(pub &'static str);

impl Resource {
    pub const SHADOW_MAPS: Resource = Resource("shadow_maps");
    pub const ALBEDO: Resource = Resource("gbuffer.albedo");
    pub const NORMAL_MATERIAL: Resource = Resource("gbuffer.normal_material");
    pub const SURFACE: Resource = Resource("gbuffer.surface");
    pub const DEPTH: Resource = Resource("gbuffer.depth");
    /// The G-buffer's baked (lightmap) target, in frames with lightmaps.
    pub const BAKED: Resource = Resource("gbuffer.baked");
    /// Screen-space ambient occlusion (`passes::ssao`), in frames that compute it.
    pub const AO: Resource = Resource("ao");
    pub const LIGHT_LISTS: Resource = Resource("light_lists");
    pub const SHADOW_STENCIL: Resource = Resource("shadow_stencil");
    /// The f32 accumulation target the additive methods resolve from.
    pub const ACCUMULATION: Resource = Resource("accumulation");
    /// Linear radiance before exposure and tonemapping (`Rgba16Float`).
    pub const HDR: Resource = Resource("hdr");
    /// The auto-exposure result (a small buffer; the pass also copies it into the view
    /// uniform, where the tonemap reads it).
    pub const EXPOSURE: Resource = Resource("exposure");
    /// The count of NaN and infinite HDR pixels (`passes::nonfinite_count`).
    pub const NONFINITE_COUNT: Resource = Resource("nonfinite_count");
    /// The output image (display format, after tonemapping): the graph's sink.
    pub const DISPLAY: Resource = Resource("display");

    /// The G-buffer as the deferred passes read it.
    pub const GBUFFER: [Resource; 4] = [
        Self::ALBEDO,
        Self::NORMAL_MATERIAL,
        Self::SURFACE,
        Self::DEPTH,
    ];

    /// How the resource is stored, for the graph picture.
    pub fn describe(self) -> &'static str {
        match self {
            Resource::SHADOW_MAPS => "depth array (shadow atlas)",
            Resource::ALBEDO => "rgba8 (albedo, occlusion)",
            Resource::SURFACE => "rg8 (roughness, metallic)",
            Resource::NORMAL_MATERIAL => "rgba32uint (normal, material id)",
            Resource::DEPTH => "depth32float",
            Resource::BAKED => "rgba16float (lightmap)",
            Resource::AO => "r8 (ambient occlusion)",
            Resource::LIGHT_LISTS => "storage buffers",
            Resource::SHADOW_STENCIL => "stencil8",
            Resource::ACCUMULATION => "rgba32float",
            Resource::HDR => "rgba16float",
            Resource::DISPLAY => "output format",
            Resource::EXPOSURE => "buffer (EV100, multiplier)",
            Resource::NONFINITE_COUNT => "buffer (u32 count)",
            _ => "custom",
        }
    }
}

/// What a pass needs this frame: its reads and writes, sub-passes it times under their
/// own names, and why it does not run (if it does not).
#[derive(Clone, Debug, Default)]
pub struct PassDecl {
    pub reads: Vec<Resource>,
    pub writes: Vec<Resource>,
    /// Sub-passes recorded by this pass, timed and reported under their own names,
    /// each with its own reason when it does not run although the pass does.
    pub subpasses: Vec<(&'static str, Option<String>)>,
    pub skip: Option<String>,
    /// The pass blends onto the HDR image it reads rather than writing a new one, so it
    /// gets no second HDR texture.
    pub in_place: bool,
}

impl PassDecl {
    pub fn new() -> PassDecl {
        PassDecl::default()
    }

    pub fn reads(mut self, r: impl IntoIterator<Item = Resource>) -> Self {
        self.reads.extend(r);
        self
    }

    pub fn writes(mut self, w: impl IntoIterator<Item = Resource>) -> Self {
        self.writes.extend(w);
        self
    }

    /// See [`PassDecl::in_place`].
    pub fn in_place(mut self) -> Self {
        self.in_place = true;
        self
    }

    /// A sub-pass that runs whenever the pass does.
    pub fn subpass(mut self, name: &'static str) -> Self {
        self.subpasses.push((name, None));
        self
    }

    /// A sub-pass with its own reason not to run.
    pub fn subpass_unless(mut self, name: &'static str, skip: Option<String>) -> Self {
        self.subpasses.push((name, skip));
        self
    }

    /// The pass does not run this frame, for `reason` (the first reason given wins).
    pub fn skip(mut self, reason: impl Into<String>) -> Self {
        self.skip.get_or_insert(reason.into());
        self
    }

    pub fn skip_if(self, reason: Option<String>) -> Self {
        match reason {
            Some(r) => self.skip(r),
            None => self,
        }
    }
}

/// One pass of the graph.
#[derive(Clone, Debug)]
pub struct Node {
    pub name: &'static str,
    pub decl: PassDecl,
    /// From outside the crate ([`CustomPass`]).
    pub custom: bool,
}

/// Why a pass is not in the compiled frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Dropped {
    /// The pass's own reason.
    Skipped(String),
    /// A resource it reads has no writer before it this frame.
    MissingInput(Resource),
    /// Nothing after it reads what it writes.
    Unread(Vec<Resource>),
}

impl std::fmt::Display for Dropped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Dropped::Skipped(r) => f.write_str(r),
            Dropped::MissingInput(r) => write!(f, "no pass before it writes `{}`", r.0),
            Dropped::Unread(w) => {
                let names: Vec<&str> = w.iter().map(|r| r.0).collect();
                write!(f, "nothing reads its output ({})", names.join(", "))
            }
        }
    }
}

/// A reader's edge: `from` wrote `resource`, `to` reads that version.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Edge {
    pub from: usize,
    pub to: usize,
    pub resource: Resource,
}

/// A frame's graph, compiled: which nodes run, in order, and why the others do not.
#[derive(Clone, Debug)]
pub struct CompiledGraph {
    pub nodes: Vec<Node>,
    /// Per node: `None` when it runs.
    pub dropped: Vec<Option<Dropped>>,
    /// Indices of the running nodes, in execution order.
    pub order: Vec<usize>,
    /// Between running nodes.
    pub edges: Vec<Edge>,
}

/// Compiles `nodes` (in registration order, which is execution order) for a frame
/// whose result is `sinks`.
pub fn compile(nodes: Vec<Node>, sinks: &[Resource]) -> CompiledGraph {
    let n = nodes.len();
    let mut dropped: Vec<Option<Dropped>> = nodes
        .iter()
        .map(|node| node.decl.skip.clone().map(Dropped::Skipped))
        .collect();
    // Forward: a read needs a writer earlier among the nodes still in. Dropping one
    // can starve a later one, so repeat until nothing changes.
    loop {
        let mut changed = false;
        let mut written = BTreeSet::new();
        for (i, node) in nodes.iter().enumerate() {
            if dropped[i].is_some() {
                continue;
            }
            if let Some(r) = node.decl.reads.iter().find(|r| !written.contains(*r)) {
                dropped[i] = Some(Dropped::MissingInput(*r));
                changed = true;
                continue;
            }
            written.extend(node.decl.writes.iter().copied());
        }
        // Backward: a node runs when it writes something a later running node (or
        // the frame's result) reads, before anything overwrites it.
        let mut needed: BTreeSet<Resource> = sinks.iter().copied().collect();
        for i in (0..n).rev() {
            if dropped[i].is_some() {
                continue;
            }
            let decl = &nodes[i].decl;
            if !decl.writes.iter().any(|w| needed.contains(w)) {
                dropped[i] = Some(Dropped::Unread(decl.writes.clone()));
                changed = true;
                continue;
            }
            for w in &decl.writes {
                needed.remove(w);
            }
            needed.extend(decl.reads.iter().copied());
        }
        if !changed {
            break;
        }
    }
    let order: Vec<usize> = (0..n).filter(|&i| dropped[i].is_none()).collect();
    let mut edges = Vec::new();
    let mut last_writer: std::collections::BTreeMap<Resource, usize> = Default::default();
    for &i in &order {
        for r in &nodes[i].decl.reads {
            if let Some(&from) = last_writer.get(r) {
                edges.push(Edge {
                    from,
                    to: i,
                    resource: *r,
                });
            }
        }
        for w in &nodes[i].decl.writes {
            last_writer.insert(*w, i);
        }
    }
    CompiledGraph {
        nodes,
        dropped,
        order,
        edges,
    }
}

impl CompiledGraph {
    pub fn runs(&self, name: &str) -> bool {
        self.order.iter().any(|&i| self.nodes[i].name == name)
    }

    /// Whether a running node after `i` reads the version of `r` that `i` writes.
    pub fn read_after(&self, i: usize, r: Resource) -> bool {
        self.edges.iter().any(|e| e.from == i && e.resource == r)
    }

    /// The graph as Graphviz DOT: passes, resources, edges, and dropped passes with
    /// their reasons.
    pub fn to_dot(&self) -> String {
        dot::write(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(name: &'static str, reads: &[Resource], writes: &[Resource]) -> Node {
        Node {
            name,
            decl: PassDecl::new()
                .reads(reads.iter().copied())
                .writes(writes.iter().copied()),
            custom: false,
        }
    }

    const A: Resource = Resource("a");

    #[test]
    fn unread_passes_drop_and_starved_readers_follow() {
        let g = compile(
            vec![
                node("gbuffer", &[], &Resource::GBUFFER),
                node("orphan", &[], &[A]),
                node("light", &Resource::GBUFFER, &[Resource::HDR]),
                node("tonemap", &[Resource::HDR], &[Resource::DISPLAY]),
            ],
            &[Resource::DISPLAY],
        );
        assert_eq!(g.order, [0, 2, 3]);
        assert_eq!(g.dropped[1], Some(Dropped::Unread(vec![A])));

        let mut skipped = node("light", &Resource::GBUFFER, &[Resource::HDR]);
        skipped.decl = skipped.decl.skip("off");
        let g = compile(
            vec![
                node("gbuffer", &[], &Resource::GBUFFER),
                skipped,
                node("tonemap", &[Resource::HDR], &[Resource::DISPLAY]),
            ],
            &[Resource::DISPLAY],
        );
        assert!(g.order.is_empty(), "{:?}", g.dropped);
        assert_eq!(g.dropped[2], Some(Dropped::MissingInput(Resource::HDR)));
        assert!(matches!(g.dropped[0], Some(Dropped::Unread(_))));
    }

    #[test]
    fn read_modify_write_keeps_its_producer_and_overwritten_writers_drop() {
        let g = compile(
            vec![
                node("light", &[], &[Resource::HDR]),
                node("fog", &[Resource::HDR], &[Resource::HDR]),
                node("tonemap", &[Resource::HDR], &[Resource::DISPLAY]),
                node("debug", &[], &[Resource::DISPLAY]),
            ],
            &[Resource::DISPLAY],
        );
        // The debug view overwrites the display image, so nothing else is needed.
        assert_eq!(g.order, [3]);
        let g = compile(
            vec![
                node("light", &[], &[Resource::HDR]),
                node("fog", &[Resource::HDR], &[Resource::HDR]),
                node("tonemap", &[Resource::HDR], &[Resource::DISPLAY]),
            ],
            &[Resource::DISPLAY],
        );
        assert_eq!(g.order, [0, 1, 2]);
        assert!(g.read_after(0, Resource::HDR) && g.read_after(1, Resource::HDR));
        assert_eq!(g.edges.len(), 2);
        assert!(g.to_dot().contains("\"fog\" -> \"tonemap\""));
    }
}
