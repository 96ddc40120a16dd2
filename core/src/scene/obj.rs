//! Reading OBJ files: a small parser of our own for `v`, `vn`, `vt`, `f`, `l`, `p`, `usemtl` and `mtllib`.
//!
//! # Why not `tobj`
//! `tobj` 4 was the plan, and its fan triangulation is the one we want, but reading its source showed that it
//! cannot meet the rest of what a scene needs, each of which was confirmed with a small program:
//! - its errors (`FaceVertexOutOfBounds`, ...) carry no line number, and we must name the line;
//! - a normal index of 0 is silently taken as "no normal" instead of being an error;
//! - an `l` statement with three or more vertices becomes triangles, and `p` statements are dropped without
//!   a trace, so they cannot be counted in a warning;
//! - with `single_index`, a mesh whose faces mix corners with and without normals gets a normal array that no
//!   longer lines up with the positions;
//! - `tobj::load_mtl_buf` panics (`unwrap` on a short array) on `Kd 0.5`, a gray written as one number, which
//!   the MTL format allows; so MTL files are read by [`super::material`]'s own parser too.
//!
//! `tobj` stays a dependency because the tests compare this parser's triangles with `tobj`'s on the real
//! meshes, where both apply.
//!
//! # What is read
//! - Triangle `i` of a mesh is the `i`-th triangle of the file after each polygon `v0 v1 ... vn` is split as
//!   the fan `(v0, vi, vi+1)`, in file order across objects, groups and materials. Nothing is reordered or
//!   merged, so a triangle index from a hit file can be looked up in the OBJ by hand.
//! - Indices are 1-based; negative ones count back from the last element defined before the face; positive
//!   ones may refer to elements defined later in the file. An index of 0 or out of range is an error with
//!   the line. So is a face with fewer than three vertices.
//! - Vertex coordinates are read as f64 (a mesh may sit 10^7 from the origin, where f32 steps by 1). One that is
//!   NaN or infinite (including MSVC's `1.#IND` and `1.#INF`), or beyond the range of `f32`, is an error with
//!   the line; extra `v` values (`w`, vertex colours) are ignored.
//! - Normals are kept per triangle corner when all three corners have one; a zero or non-finite normal is
//!   no error, the triangle just gets no normals and the shader uses the geometric one.
//! - `l` (lines) and `p` (points) are skipped and counted in a warning. Texture coordinates are checked for
//!   their index and otherwise ignored, as are groups, objects, smoothing groups and free-form geometry.
//! - `usemtl` names are resolved against every library named by `mtllib` anywhere in the file, so the order
//!   of the two does not matter. Library names are split at whitespace, as the format says.
//! - Text after `#` is a comment; lines may end in `\r\n`; bytes that are not UTF-8 (in comments, say) are
//!   tolerated.

use std::collections::HashMap;

use glam::{DVec3, Vec3};

use super::error::SceneError;

/// One triangle as the OBJ file gives it, before the mesh's transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ObjTriangle {
    /// The corners, in the order the face lists them (so the winding is the file's), as read (f64).
    pub positions: [DVec3; 3],
    /// The corners' normals as written (not normalized), if all three corners have one.
    pub normals: Option<[Vec3; 3]>,
    /// The `usemtl` in effect, as an index into [`ObjMesh::material_names`]; `None` before any `usemtl`.
    pub material: Option<u32>,
}

/// Everything the scene needs from one OBJ file.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ObjMesh {
    /// The triangles in file order, fan-split.
    pub triangles: Vec<ObjTriangle>,
    /// Every `usemtl` name, in order of first use; triangles refer to them by index.
    pub material_names: Vec<String>,
    /// Every `mtllib` name as written, in file order.
    pub material_libraries: Vec<String>,
    /// Problems that did not stop loading.
    pub warnings: Vec<String>,
}

/// One face corner: 0-based indices, not yet checked against the final counts.
#[derive(Debug, Clone, Copy)]
struct Corner {
    /// The position.
    vertex: usize,
    /// The normal, if the corner names one.
    normal: Option<usize>,
}

/// One face: a run of corners.
#[derive(Debug, Clone, Copy)]
struct Face {
    /// The 1-based line, for errors found once the whole file is read.
    line: usize,
    /// Where its corners start in the corner list.
    start: usize,
    /// How many corners it has (at least 3).
    len: usize,
    /// The `usemtl` in effect.
    material: Option<u32>,
}

/// The kinds of element a face index can refer to, for messages.
#[derive(Debug, Clone, Copy)]
enum Element {
    /// `v`.
    Vertex,
    /// `vt`.
    TexCoord,
    /// `vn`.
    Normal,
}

impl Element {
    /// How a face index of this kind is called in messages.
    fn index_name(self) -> &'static str {
        match self {
            Element::Vertex => "face index",
            Element::TexCoord => "texture coordinate index",
            Element::Normal => "normal index",
        }
    }

    /// The plural of the element, for messages.
    fn plural(self) -> &'static str {
        match self {
            Element::Vertex => "vertices",
            Element::TexCoord => "texture coordinates",
            Element::Normal => "normals",
        }
    }
}

/// The parser's state while reading lines.
struct Parser<'a> {
    /// The file, as named in the bundle.
    file: &'a str,
    /// `v` positions so far, in f64.
    positions: Vec<DVec3>,
    /// `vn` normals so far.
    normals: Vec<Vec3>,
    /// How many `vt` lines so far; only their count matters.
    texcoords: usize,
    /// The largest positive texture coordinate index and its line, checked at the end because texture
    /// coordinates are not stored.
    largest_texcoord: Option<(usize, usize)>,
    /// Every face's corners, one after the other.
    corners: Vec<Corner>,
    /// The faces.
    faces: Vec<Face>,
    /// How many triangles the faces make so far, to stop at the limit before storing them all.
    triangle_count: usize,
    /// The limit on triangles.
    max_triangles: usize,
    /// `usemtl` names in order of first use, and their indices.
    material_names: Vec<String>,
    /// The index of each name in `material_names`.
    material_index: HashMap<String, u32>,
    /// The `usemtl` in effect.
    current_material: Option<u32>,
    /// `mtllib` names in file order.
    material_libraries: Vec<String>,
    /// `l` statements skipped.
    lines_skipped: usize,
    /// `p` statements skipped.
    points_skipped: usize,
}

/// Parses an OBJ file; `file` names it in errors and warnings. More than `max_triangles` triangles is an
/// error, so a huge file fails before its triangles fill memory.
pub(crate) fn parse_obj(file: &str, bytes: &[u8], max_triangles: usize) -> Result<ObjMesh, SceneError> {
    let mut parser = Parser {
        file,
        positions: Vec::new(),
        normals: Vec::new(),
        texcoords: 0,
        largest_texcoord: None,
        corners: Vec::new(),
        faces: Vec::new(),
        triangle_count: 0,
        max_triangles,
        material_names: Vec::new(),
        material_index: HashMap::new(),
        current_material: None,
        material_libraries: Vec::new(),
        lines_skipped: 0,
        points_skipped: 0,
    };
    for (index, line) in bytes.split(|&byte| byte == b'\n').enumerate() {
        parser.line(index + 1, &String::from_utf8_lossy(line))?;
    }
    parser.finish()
}

/// The material library names of every `mtllib` line, as written; what a bundle reads besides the OBJ.
pub(crate) fn mtllib_references(bytes: &[u8]) -> Vec<String> {
    let mut libraries = Vec::new();
    for line in bytes.split(|&byte| byte == b'\n') {
        let text = String::from_utf8_lossy(line);
        let mut words = words(&text);
        if words.next() == Some("mtllib") {
            libraries.extend(words.map(str::to_owned));
        }
    }
    libraries
}

/// The words of a line up to a comment.
fn words(text: &str) -> impl Iterator<Item = &str> {
    text.split_whitespace().take_while(|word| !word.starts_with('#'))
}

/// Parses an OBJ number, reading MSVC's `1.#IND` / `1.#QNAN` as NaN and `1.#INF` as infinity so that they
/// get the same treatment as `nan` and `inf`; `None` if it is no number at all.
fn parse_number(word: &str) -> Option<f64> {
    if let Ok(value) = word.parse::<f64>() {
        return Some(value);
    }
    let upper = word.to_ascii_uppercase();
    if upper.contains("#IND") || upper.contains("#QNAN") || upper.contains("#SNAN") {
        Some(f64::NAN)
    } else if upper.contains("#INF") {
        Some(if upper.starts_with('-') { f64::NEG_INFINITY } else { f64::INFINITY })
    } else {
        None
    }
}

impl Parser<'_> {
    /// Reads one line.
    fn line(&mut self, number: usize, text: &str) -> Result<(), SceneError> {
        let mut words = words(text);
        let Some(keyword) = words.next() else {
            return Ok(());
        };
        match keyword {
            "v" => self.vertex(number, words),
            "vn" => self.normal(number, words),
            "vt" => {
                self.texcoords += 1;
                Ok(())
            }
            "f" => self.face(number, words),
            "l" => {
                self.lines_skipped += 1;
                Ok(())
            }
            "p" => {
                self.points_skipped += 1;
                Ok(())
            }
            "usemtl" => {
                let name = text.trim_start().get("usemtl".len()..).unwrap_or("").trim();
                self.current_material = (!name.is_empty()).then(|| self.material(name));
                Ok(())
            }
            "mtllib" => {
                self.material_libraries.extend(words.map(str::to_owned));
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// The index of a `usemtl` name, adding it on first use.
    fn material(&mut self, name: &str) -> u32 {
        if let Some(&index) = self.material_index.get(name) {
            return index;
        }
        // Fewer names than faces, and faces are limited to far below u32::MAX.
        let index = u32::try_from(self.material_names.len()).unwrap_or(u32::MAX);
        self.material_names.push(name.to_owned());
        self.material_index.insert(name.to_owned(), index);
        index
    }

    /// Reads the three numbers of a `v` or `vn` line.
    fn three_numbers<'w>(
        &self,
        number: usize,
        what: &str,
        mut words: impl Iterator<Item = &'w str>,
    ) -> Result<([f64; 3], [&'w str; 3]), SceneError> {
        let mut values = [0.0; 3];
        let mut written = [""; 3];
        for (value, word) in values.iter_mut().zip(written.iter_mut()) {
            let Some(next) = words.next() else {
                return Err(SceneError::at_line(self.file, number, format!("{what} needs three numbers")));
            };
            *word = next;
            *value = parse_number(next)
                .ok_or_else(|| SceneError::at_line(self.file, number, format!("{what}: {next:?} is not a number")))?;
        }
        Ok((values, written))
    }

    /// Reads a `v` line.
    fn vertex<'w>(&mut self, number: usize, words: impl Iterator<Item = &'w str>) -> Result<(), SceneError> {
        let ordinal = self.positions.len() + 1;
        let (values, written) = self.three_numbers(number, "vertex", words)?;
        for (value, word) in values.iter().zip(written) {
            if value.is_nan() {
                return Err(SceneError::at_line(
                    self.file,
                    number,
                    format!("vertex {ordinal} has a NaN coordinate ({word})"),
                ));
            }
            if value.is_infinite() {
                return Err(SceneError::at_line(
                    self.file,
                    number,
                    format!("vertex {ordinal} has an infinite coordinate ({word})"),
                ));
            }
            if value.abs() > f64::from(f32::MAX) {
                return Err(SceneError::at_line(
                    self.file,
                    number,
                    format!("vertex {ordinal} has a coordinate beyond the range of f32 ({word})"),
                ));
            }
        }
        self.positions.push(DVec3::from_array(values));
        Ok(())
    }

    /// Reads a `vn` line; any numbers will do, a bad normal only costs the triangle its normals.
    fn normal<'w>(&mut self, number: usize, words: impl Iterator<Item = &'w str>) -> Result<(), SceneError> {
        let (values, _) = self.three_numbers(number, "normal", words)?;
        self.normals.push(DVec3::from_array(values).as_vec3());
        Ok(())
    }

    /// Reads an `f` line into corners; the indices are checked for 0 and for negative ones reaching back
    /// too far here, and for positive ones beyond the end once the whole file is read.
    fn face<'w>(&mut self, number: usize, words: impl Iterator<Item = &'w str>) -> Result<(), SceneError> {
        let start = self.corners.len();
        for word in words {
            let corner = self.corner(number, word)?;
            self.corners.push(corner);
            // Refused at the corner that crosses the limit (a face of n corners makes n - 2 triangles), so one
            // huge face stores no more corners than the limit allows.
            let made = (self.corners.len() - start).saturating_sub(2);
            if self.triangle_count.saturating_add(made) > self.max_triangles {
                return Err(SceneError::TooManyTriangles { file: self.file.to_owned(), limit: self.max_triangles });
            }
        }
        let len = self.corners.len() - start;
        if len < 3 {
            let noun = if len == 1 { "vertex" } else { "vertices" };
            return Err(SceneError::at_line(
                self.file,
                number,
                format!("face has {len} {noun}; a face needs at least 3"),
            ));
        }
        self.triangle_count += len - 2;
        self.faces.push(Face { line: number, start, len, material: self.current_material });
        Ok(())
    }

    /// Reads one `v`, `v/vt`, `v//vn` or `v/vt/vn` corner.
    fn corner(&mut self, number: usize, word: &str) -> Result<Corner, SceneError> {
        let mut parts = word.split('/');
        let vertex = parts.next().unwrap_or("");
        let texcoord = parts.next().unwrap_or("");
        let normal = parts.next().unwrap_or("");
        if parts.next().is_some() || vertex.is_empty() {
            return Err(SceneError::at_line(
                self.file,
                number,
                format!("face corner {word:?} is not v, v/vt, v//vn or v/vt/vn"),
            ));
        }
        let vertex = self.index(number, word, vertex, Element::Vertex, self.positions.len())?;
        if !texcoord.is_empty() {
            let index = self.index(number, word, texcoord, Element::TexCoord, self.texcoords)?;
            if index >= self.texcoords && self.largest_texcoord.is_none_or(|(largest, _)| index > largest) {
                self.largest_texcoord = Some((index, number));
            }
        }
        let normal = if normal.is_empty() {
            None
        } else {
            Some(self.index(number, word, normal, Element::Normal, self.normals.len())?)
        };
        Ok(Corner { vertex, normal })
    }

    /// Turns a 1-based or negative index into a 0-based one; `defined` is how many such elements come before
    /// this line.
    fn index(
        &self,
        number: usize,
        word: &str,
        index: &str,
        element: Element,
        defined: usize,
    ) -> Result<usize, SceneError> {
        let name = element.index_name();
        let value: i64 = index.parse().map_err(|_| {
            SceneError::at_line(self.file, number, format!("face corner {word:?}: {index:?} is not an integer"))
        })?;
        let resolved = match value {
            0 => None,
            positive if positive > 0 => usize::try_from(positive - 1).ok(),
            negative => usize::try_from(negative.unsigned_abs()).ok().and_then(|back| defined.checked_sub(back)),
        };
        resolved.ok_or_else(|| {
            let message = if value < 0 {
                format!(
                    "{name} {value} out of range (only {defined} {} are defined before this line)",
                    element.plural()
                )
            } else {
                format!("{name} {value} is invalid: OBJ indices start at 1")
            };
            SceneError::at_line(self.file, number, message)
        })
    }

    /// Checks the indices against the final counts and fan-splits every face into triangles.
    fn finish(self) -> Result<ObjMesh, SceneError> {
        if let Some((index, line)) = self.largest_texcoord.filter(|(index, _)| *index >= self.texcoords) {
            return Err(self.out_of_range(line, Element::TexCoord, index));
        }
        let mut triangles = Vec::with_capacity(self.triangle_count);
        for face in &self.faces {
            let corners = self.corners.get(face.start..face.start + face.len).unwrap_or_default();
            let mut resolved = Vec::with_capacity(corners.len());
            for corner in corners {
                let position = *self
                    .positions
                    .get(corner.vertex)
                    .ok_or_else(|| self.out_of_range(face.line, Element::Vertex, corner.vertex))?;
                let normal = match corner.normal {
                    Some(index) => Some(
                        *self.normals.get(index).ok_or_else(|| self.out_of_range(face.line, Element::Normal, index))?,
                    ),
                    None => None,
                };
                resolved.push((position, normal));
            }
            if let Some((&first, rest)) = resolved.split_first() {
                for pair in rest.windows(2) {
                    if let [second, third] = pair {
                        triangles.push(triangle([first, *second, *third], face.material));
                    }
                }
            }
        }
        let mut warnings = Vec::new();
        for (count, what) in [(self.lines_skipped, "line (l) statement"), (self.points_skipped, "point (p) statement")]
        {
            if count > 0 {
                warnings.push(format!(
                    "{}: {count} {what}{} skipped: only faces are rendered",
                    self.file,
                    plural(count)
                ));
            }
        }
        Ok(ObjMesh {
            triangles,
            material_names: self.material_names,
            material_libraries: self.material_libraries,
            warnings,
        })
    }

    /// The error for a positive index beyond the whole file's count; `index` is 0-based.
    fn out_of_range(&self, line: usize, element: Element, index: usize) -> SceneError {
        let count = match element {
            Element::Vertex => self.positions.len(),
            Element::TexCoord => self.texcoords,
            Element::Normal => self.normals.len(),
        };
        SceneError::at_line(
            self.file,
            line,
            format!(
                "{} {} out of range (the file has {count} {})",
                element.index_name(),
                index.saturating_add(1),
                element.plural()
            ),
        )
    }
}

/// A triangle from three resolved corners; normals only if all three have one.
fn triangle(corners: [(DVec3, Option<Vec3>); 3], material: Option<u32>) -> ObjTriangle {
    let [(a, na), (b, nb), (c, nc)] = corners;
    let normals = match (na, nb, nc) {
        (Some(na), Some(nb), Some(nc)) => Some([na, nb, nc]),
        _ => None,
    };
    ObjTriangle { positions: [a, b, c], normals, material }
}

/// `"s"` unless `count` is 1.
pub(crate) fn plural(count: usize) -> &'static str {
    if count == 1 {
        ""
    } else {
        "s"
    }
}
