//! Which PLY elements and properties the mesh is read from: the vertex
//! element's positions, colours and normals found by name, the face (or
//! triangle-strip) element's index list, and what is reported as ignored.

use super::header::{names, scalar, triple, Element, Kind};
use crate::error::{Error, Location, Result};
use crate::io::{ReadReport, Warnings};
use std::path::Path;

/// What a property of the vertex element is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Role {
    Skip,
    Position(usize),
    Colour(usize),
    Normal,
}

/// The elements and properties the mesh is read from.
pub(super) struct Layout {
    /// The vertex element.
    pub(super) vi: usize,
    /// The role of each property of the vertex element.
    pub(super) roles: Vec<Role>,
    /// The vertex element has usable colours.
    pub(super) has_colours: bool,
    /// The vertex element has usable normals.
    pub(super) normals_ok: bool,
    /// The element the triangles come from.
    pub(super) tri_elem: Option<usize>,
    /// That element holds triangle strips.
    pub(super) strips: bool,
    /// Its vertex index list.
    pub(super) face_list: Option<usize>,
}

impl Layout {
    /// Finds the layout of `elements`; warnings for colours and normals
    /// that are dropped, texture coordinates and ignored elements go to
    /// `warnings` and `report`.
    pub(super) fn of(
        elements: &[Element],
        path: &Path,
        warnings: &mut Warnings,
        report: &mut ReadReport,
    ) -> Result<Layout> {
        check_unique(elements, path)?;
        let vi = elements
            .iter()
            .position(|e| e.name == "vertex")
            .ok_or_else(|| {
                Error::format(
                    path,
                    Location::File,
                    "an `element vertex <count>` in the header",
                    "no vertex element",
                    "is this a mesh? a PLY mesh declares its vertices first",
                )
            })?;
        let (roles, has_colours, normals_ok) = vertex_roles(&elements[vi], path, warnings, report)?;
        let (tri_elem, strips, face_list) = triangle_element(elements, path, report)?;
        for e in elements {
            if !(e.name == "vertex"
                || Some(e.name.as_str()) == tri_elem.map(|k| elements[k].name.as_str()))
            {
                report
                    .ignored
                    .push(format!("element `{}` ({} items)", e.name, e.count));
            }
        }
        Ok(Layout {
            vi,
            roles,
            has_colours,
            normals_ok,
            tri_elem,
            strips,
            face_list,
        })
    }
}

/// Refuses a second `vertex`, `face` or `tristrips` element.
fn check_unique(elements: &[Element], path: &Path) -> Result<()> {
    for (i, e) in elements.iter().enumerate() {
        if elements[..i].iter().any(|other| other.name == e.name)
            && matches!(e.name.as_str(), "vertex" | "face" | "tristrips")
        {
            return Err(Error::format(
                path,
                Location::Line(e.line),
                format!("one `{}` element", e.name),
                "a second one",
                "merge the elements or remove one",
            ));
        }
    }
    Ok(())
}

/// The roles of the vertex element `ve`'s properties, whether it has
/// colours and whether it has normals.
fn vertex_roles(
    ve: &Element,
    path: &Path,
    warnings: &mut Warnings,
    report: &mut ReadReport,
) -> Result<(Vec<Role>, bool, bool)> {
    let mut roles = vec![Role::Skip; ve.props.len()];
    for (k, name) in ["x", "y", "z"].iter().enumerate() {
        match scalar(ve, &[name]) {
            Some(i) => roles[i] = Role::Position(k),
            None => {
                return Err(Error::format(
                    path,
                    Location::Line(ve.line),
                    format!("a scalar property `{name}` in the vertex element"),
                    format!("properties {}", names(ve)),
                    "the vertex element needs x, y and z",
                ))
            }
        }
    }
    let mut has_colours = false;
    match triple(
        ve,
        &[
            ["red", "green", "blue"],
            ["diffuse_red", "diffuse_green", "diffuse_blue"],
        ],
    ) {
        Ok(Some(c)) => {
            has_colours = true;
            for (k, i) in c.into_iter().enumerate() {
                roles[i] = Role::Colour(k);
            }
        }
        Ok(None) => {}
        Err(why) => warnings.add("colour", || {
            format!(
                "line {}: the vertex element has {why}: the colours are dropped",
                ve.line
            )
        }),
    }
    let mut normals_ok = false;
    match triple(ve, &[["nx", "ny", "nz"]]) {
        Ok(Some(n)) => {
            normals_ok = true;
            for i in n {
                roles[i] = Role::Normal;
            }
        }
        Ok(None) => {}
        Err(why) => warnings.add("normal", || {
            format!(
                "line {}: the vertex element has {why}: the normals are dropped",
                ve.line
            )
        }),
    }
    let uv = [
        ["u", "v"],
        ["s", "t"],
        ["texture_u", "texture_v"],
        ["texture_s", "texture_t"],
    ]
    .iter()
    .find(|[a, b]| scalar(ve, &[a]).is_some() && scalar(ve, &[b]).is_some());
    if let Some([a, b]) = uv {
        report.texture_coordinates = Some(format!("per vertex (`{a}`, `{b}`)"));
    }
    Ok((roles, has_colours, normals_ok))
}

/// The element the triangles come from (`face`, else `tristrips`),
/// whether it holds strips, and its vertex index list.
fn triangle_element(
    elements: &[Element],
    path: &Path,
    report: &mut ReadReport,
) -> Result<(Option<usize>, bool, Option<usize>)> {
    let index_list = |e: &Element| {
        e.props.iter().position(|p| {
            (p.name == "vertex_indices" || p.name == "vertex_index")
                && matches!(p.kind, Kind::List(c, i) if c.is_int() && i.is_int())
        })
    };
    let fi = elements.iter().position(|e| e.name == "face");
    let si = match fi {
        Some(_) => None,
        None => elements.iter().position(|e| e.name == "tristrips"),
    };
    let mut face_list = None;
    if let Some(k) = fi.or(si) {
        let fe = &elements[k];
        match index_list(fe) {
            Some(li) => face_list = Some(li),
            None => {
                return Err(Error::format(
                    path,
                    Location::Line(fe.line),
                    format!(
                        "a property `list <int type> <int type> vertex_indices` in the {} element",
                        fe.name
                    ),
                    format!("properties {}", names(fe)),
                    "faces must list their vertex indices as integers",
                ))
            }
        }
        if fi.is_some() {
            if let Some(p) = fe
                .props
                .iter()
                .find(|p| p.name.contains("texcoord") && matches!(p.kind, Kind::List(..)))
            {
                report.texture_coordinates = Some(format!("per face corner (`{}`)", p.name));
            }
        }
    }
    Ok((fi.or(si), si.is_some(), face_list))
}
