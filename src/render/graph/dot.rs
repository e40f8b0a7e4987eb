//! Graphviz DOT for a compiled frame graph.

use super::{CompiledGraph, Resource};
use std::fmt::Write;

fn quote(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

/// Running passes are boxes in execution order, joined by the resources they hand on;
/// the resources nothing in the frame writes (the display image the frame ends in)
/// are ellipses; dropped passes are grey, dashed, with their reason.
pub(super) fn write(g: &CompiledGraph) -> String {
    let mut s = String::from(
        "digraph frame {\n  rankdir=LR;\n  node [fontname=\"Helvetica\", fontsize=10];\n  \
         edge [fontname=\"Helvetica\", fontsize=9];\n",
    );
    for (i, node) in g.nodes.iter().enumerate() {
        let name = quote(node.name);
        match &g.dropped[i] {
            None => {
                let subs: Vec<&str> = node
                    .decl
                    .subpasses
                    .iter()
                    .filter(|(n, skip)| skip.is_none() && *n != node.name)
                    .map(|(n, _)| *n)
                    .collect();
                let label = if subs.is_empty() {
                    name.clone()
                } else {
                    format!("{name}\\n({})", quote(&subs.join(", ")))
                };
                let colour = if node.custom { "#fde9c9" } else { "#d7e8fb" };
                let _ = writeln!(
                    s,
                    "  \"{name}\" [shape=box, style=\"rounded,filled\", fillcolor=\"{colour}\", label=\"{label}\"];"
                );
            }
            Some(why) => {
                let _ = writeln!(
                    s,
                    "  \"{name}\" [shape=box, style=\"rounded,dashed\", color=grey, fontcolor=grey40, \
                     label=\"{name}\\n{}\"];",
                    wrap(&quote(&why.to_string()), 40)
                );
            }
        }
    }
    // One edge per pair of passes, labelled with everything handed over.
    let mut pairs: Vec<((usize, usize), Vec<&str>)> = Vec::new();
    for e in &g.edges {
        match pairs.iter_mut().find(|(k, _)| *k == (e.from, e.to)) {
            Some((_, names)) => names.push(e.resource.0),
            None => pairs.push(((e.from, e.to), vec![e.resource.0])),
        }
    }
    for ((from, to), names) in pairs {
        let _ = writeln!(
            s,
            "  \"{}\" -> \"{}\" [label=\"{}\"];",
            quote(g.nodes[from].name),
            quote(g.nodes[to].name),
            names
                .iter()
                .map(|n| quote(n))
                .collect::<Vec<_>>()
                .join("\\n")
        );
    }
    // The frame's result: the last writer of the display image.
    if let Some(&last) = g
        .order
        .iter()
        .rev()
        .find(|&&i| g.nodes[i].decl.writes.contains(&Resource::DISPLAY))
    {
        let _ = writeln!(
            s,
            "  \"output\" [shape=ellipse, style=filled, fillcolor=\"#e2f4dc\"];\n  \"{}\" -> \"output\" [label=\"display\"];",
            quote(g.nodes[last].name)
        );
    }
    // Dropped passes in one grey column, out of the frame's flow.
    let dropped: Vec<String> = (0..g.nodes.len())
        .filter(|&i| g.dropped[i].is_some())
        .map(|i| format!("\"{}\"", quote(g.nodes[i].name)))
        .collect();
    if !dropped.is_empty() {
        let _ = writeln!(
            s,
            "  subgraph cluster_dropped {{\n    label=\"not in this frame\"; color=grey; fontcolor=grey40;\n    {};\n  }}",
            dropped.join("; ")
        );
    }
    s.push_str("}\n");
    s
}

/// Breaks `text` into lines of about `width` characters at spaces (DOT's `\n`).
fn wrap(text: &str, width: usize) -> String {
    let mut out = String::new();
    let mut line = 0;
    for word in text.split(' ') {
        if line > 0 && line + word.len() > width {
            out.push('\n');
            line = 0;
        } else if line > 0 {
            out.push(' ');
            line += 1;
        }
        out.push_str(word);
        line += word.len();
    }
    out.replace('\n', "\\n")
}
