//! Eric Haines's Neutral File Format (NFF), complete: `v`, `b`, `l`, `f`, `c`, `s`, `p`, `pp`, `#`.
//!
//! The spec (`scenes/spd/NFF.TXT`) lays each entity out over fixed lines, but SPD's own
//! files do not keep to it (`jacks` and `tree` write a cone's two points on the `c` line),
//! and every entity is a keyword followed by a known number of numbers. So the reader
//! treats the file as one stream of whitespace-separated tokens, where `#` starts a
//! comment running to the end of its line and line breaks mean nothing. The only
//! look-ahead is for the optional colour of `l` and the keywords of the `v` block.
//!
//! Leniencies, each because the spec only recommends or real files differ:
//! - `v` and `l` may come after objects (the spec's order is for hidden-surface machines);
//! - the keywords of the `v` block may come in any order, and `hither` may be left out
//!   (NFF before version 2.7 had none; it then defaults to 0).
//!
//! What is not accepted is reported as `path:line:col: expected …, found …`, pointing at
//! the offending token (or just after the last token for "end of file"): non-finite
//! numbers, vertex counts below 3, a missing or incomplete `v` block, a second `v`
//! block, unknown keywords, truncated entities, and a cone whose radii disagree in sign.
//!
//! Degenerate primitives that a tracer could only get wrong (zero-radius spheres, cones
//! with no radius or no axis, polygons and triangles without area) are dropped and
//! counted in [`Scene::skipped`]; the reader itself prints nothing.

use crate::error::shorten;
use crate::geometry::{self, DEGENERATE, ViewFault, polygon_has_no_area, unit_normals};
use crate::{
    Camera, Material, MaterialId, NFF_AMBIENT, Object, PointLight, Scene, SceneError, Shape, nff_light_intensity,
};
use glam::Vec3;
use std::collections::HashMap;
use std::path::Path;

/// Reads an NFF scene file (gzipped or not).
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    parse(&crate::read_text(path)?, path)
}

/// Reads the text of an NFF scene; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut parser = Parser::new(text, path);
    while let Some(token) = parser.tokens.next() {
        parser.entity(token)?;
    }
    parser.finish()
}

/// Vertex lists are preallocated at most this long, so a lying count in a short file
/// (`p 4000000000`) fails at the end of the file instead of exhausting memory first.
const MAX_PREALLOCATED: usize = 1024;

/// The keywords of the `v` block, in the spec's order.
const VIEW_KEYWORDS: [&str; 6] = ["from", "at", "up", "angle", "hither", "resolution"];
const FROM: usize = 0;
const AT: usize = 1;
const UP: usize = 2;
const ANGLE: usize = 3;
const HITHER: usize = 4;
const RESOLUTION: usize = 5;

/// A word of the file, with what is needed to say where it is. The column is worked
/// out only when an error is reported.
#[derive(Clone, Copy, Debug)]
struct Token<'a> {
    text: &'a str,
    /// The whole line the token is on, comment included; `text` is a slice of it.
    line_text: &'a str,
    line: usize,
}

impl Token<'_> {
    /// 1-based column in characters (not bytes) of the token's first character.
    fn column(&self) -> usize {
        let offset = self.text.as_ptr() as usize - self.line_text.as_ptr() as usize;
        self.line_text[..offset].chars().count() + 1
    }

    /// Column just after the token, where "end of file" is reported.
    fn end_column(&self) -> usize {
        self.column() + self.text.chars().count()
    }
}

/// Splits the text into tokens line by line, without allocating.
struct Tokens<'a> {
    lines: std::str::Split<'a, char>,
    line: usize,
    line_text: &'a str,
    words: std::str::SplitAsciiWhitespace<'a>,
    peeked: Option<Token<'a>>,
    /// The last token handed out: once the tokens run out, the end of the file.
    last: Option<Token<'a>>,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Self {
        Tokens {
            // Splitting on '\n' alone leaves a CRLF file's '\r' as trailing whitespace.
            lines: text.split('\n'),
            line: 0,
            line_text: "",
            words: "".split_ascii_whitespace(),
            peeked: None,
            last: None,
        }
    }

    fn fetch(&mut self) -> Option<Token<'a>> {
        loop {
            if let Some(text) = self.words.next() {
                let (line_text, line) = (self.line_text, self.line);
                return Some(Token { text, line_text, line });
            }
            let line_text = self.lines.next()?;
            self.line += 1;
            self.line_text = line_text;
            let code = line_text.find('#').map_or(line_text, |hash| &line_text[..hash]);
            self.words = code.split_ascii_whitespace();
        }
    }

    fn peek(&mut self) -> Option<Token<'a>> {
        if self.peeked.is_none() {
            self.peeked = self.fetch();
        }
        self.peeked
    }

    fn next(&mut self) -> Option<Token<'a>> {
        let token = self.peeked.take().or_else(|| self.fetch());
        if token.is_some() {
            self.last = token;
        }
        token
    }

    /// Line and column of "end of file": just after the last token, or 1:1 when there is none.
    fn end(&self) -> (usize, usize) {
        self.last.map_or((1, 1), |t| (t.line, t.end_column()))
    }
}

struct Parser<'a> {
    tokens: Tokens<'a>,
    path: &'a Path,
    scene: Scene,
    view_seen: bool,
    /// Material of the objects that follow: the last `f`, or the default white one
    /// (created when an object comes before any `f`).
    current_material: Option<MaterialId>,
    /// `f` materials by the bits of their eight numbers, so that repeated `f` lines
    /// (lattice has 8281 of them) share one material.
    fills: HashMap<[u32; 8], MaterialId>,
}

impl<'a> Parser<'a> {
    fn new(text: &'a str, path: &'a Path) -> Self {
        Parser {
            tokens: Tokens::new(text),
            path,
            scene: Scene::default(),
            view_seen: false,
            current_material: None,
            fills: HashMap::new(),
        }
    }

    fn entity(&mut self, keyword: Token<'a>) -> Result<(), SceneError> {
        let before = self.scene.objects.len();
        self.entity_body(keyword)?;
        // Bounds past the f32 range cannot be traced (nor built into a BVH).
        let far = self.scene.objects[before..].iter().map(|o| geometry::reach(&o.shape)).fold(0.0, f64::max);
        if far.is_nan() || far > geometry::MAX_REACH {
            let what = match keyword.text {
                "s" => "a sphere",
                "c" => "a cone",
                "p" => "a polygon",
                _ => "a patch",
            };
            return Err(self.located(keyword, &geometry::out_of_reach(what, far)));
        }
        Ok(())
    }

    fn entity_body(&mut self, keyword: Token<'a>) -> Result<(), SceneError> {
        match keyword.text {
            "v" => self.view(keyword),
            "b" => {
                self.scene.background = self.vec3("background colour")?;
                Ok(())
            }
            "l" => self.light(),
            "f" => self.fill(),
            "c" => self.cone(),
            "s" => self.sphere(),
            "p" => self.polygon(),
            "pp" => self.patch(),
            _ => Err(self.error(keyword, "one of v, b, l, f, c, s, p, pp")),
        }
    }

    /// Light intensities depend on how many lights there are, so they are set last.
    fn finish(mut self) -> Result<Scene, SceneError> {
        if !self.view_seen {
            return Err(self.end_error("a view block (v)"));
        }
        let intensity = nff_light_intensity(self.scene.lights.len());
        for light in &mut self.scene.lights {
            light.color *= intensity;
        }
        self.scene.ambient = Vec3::splat(NFF_AMBIENT);
        Ok(self.scene)
    }

    // --- Entities -------------------------------------------------------------------

    fn view(&mut self, v: Token<'a>) -> Result<(), SceneError> {
        if self.view_seen {
            return Err(self.error(v, "one view block only"));
        }
        self.view_seen = true;
        let mut camera = Camera { hither: 0.0, ..Camera::default() };
        // The token of each keyword once it has been read, for checks and errors.
        let mut seen: [Option<Token<'a>>; 6] = [None; 6];
        while let Some(token) = self.tokens.peek() {
            let Some(k) = VIEW_KEYWORDS.iter().position(|&w| w == token.text) else {
                break;
            };
            if seen[k].is_some() {
                break;
            }
            seen[k] = self.tokens.next();
            match k {
                FROM => camera.from = self.vec3("view from")?,
                AT => camera.at = self.vec3("view at")?,
                UP => camera.up = self.vec3("view up")?,
                ANGLE => camera.fov_deg = self.angle()?,
                HITHER => camera.hither = self.hither()?,
                RESOLUTION => {
                    camera.width = self.resolution("horizontal resolution")?;
                    camera.height = self.resolution("vertical resolution")?;
                }
                _ => unreachable!("`k` indexes VIEW_KEYWORDS"),
            }
        }
        if let Some(missing) = (0..6).find(|&k| k != HITHER && seen[k].is_none()) {
            let expected = format!("`{}` in the view block", VIEW_KEYWORDS[missing]);
            return Err(self.error_here(&expected));
        }
        self.check_view_vectors(&camera, [seen[FROM], seen[AT], seen[UP]].map(|t| t.unwrap_or(v)))?;
        self.scene.camera = camera;
        Ok(())
    }

    /// A camera without a view direction, or with `up` along it, has no image plane.
    fn check_view_vectors(&self, camera: &Camera, [from, at, up]: [Token; 3]) -> Result<(), SceneError> {
        geometry::check_view(camera).map_err(|fault| match fault {
            ViewFault::AtIsFrom => self.located(at, "expected `at` to differ from `from`"),
            ViewFault::UpAlongView => self.located(up, "expected an `up` vector not along the view direction"),
            ViewFault::TooFar(far) => {
                let token = if camera.from.abs().max_element() as f64 == far { from } else { at };
                self.located(token, &geometry::out_of_reach("a camera", far))
            }
        })
    }

    fn light(&mut self) -> Result<(), SceneError> {
        let position = self.vec3("light position")?;
        // The colour is optional: it is there when the next token is a number.
        let colour_follows = self.tokens.peek().is_some_and(|t| looks_numeric(t.text));
        let color = if colour_follows { self.vec3("light colour")? } else { Vec3::ONE };
        self.scene.lights.push(PointLight { position, color });
        Ok(())
    }

    fn fill(&mut self) -> Result<(), SceneError> {
        let material = Material {
            name: String::new(),
            color: self.vec3("fill colour")?,
            kd: self.number("fill Kd")?,
            ks: self.number("fill Ks")?,
            shine: self.number("fill Shine")?,
            transmittance: self.number("fill T")?,
            ior: self.number("fill index of refraction")?,
            two_sided: false,
        };
        self.current_material = Some(self.intern_fill(material));
        Ok(())
    }

    /// Returns the id of an identical earlier `f` material, or adds this one as `f<n>`.
    fn intern_fill(&mut self, mut material: Material) -> MaterialId {
        let m = &material;
        let numbers = [m.color.x, m.color.y, m.color.z, m.kd, m.ks, m.shine, m.transmittance, m.ior];
        // `+ 0.0` turns -0 into 0, so the two spellings of zero make one material.
        let key = numbers.map(|x| (x + 0.0).to_bits());
        if let Some(&id) = self.fills.get(&key) {
            return id;
        }
        material.name = format!("f{}", self.fills.len() + 1);
        let id = self.scene.add_material(material);
        self.fills.insert(key, id);
        id
    }

    fn sphere(&mut self) -> Result<(), SceneError> {
        let center = self.vec3("sphere centre")?;
        let radius = self.number("sphere radius")?;
        if radius == 0.0 {
            self.scene.skipped += 1;
            return Ok(());
        }
        // A negative radius is NFF's flag for "only the inside is visible".
        let sphere = Shape::Sphere { center, radius: radius.abs(), inside: radius < 0.0 };
        self.add_object(sphere);
        Ok(())
    }

    fn cone(&mut self) -> Result<(), SceneError> {
        let base = self.vec3("cone base")?;
        let base_radius = self.number("cone base radius")?;
        let apex = self.vec3("cone apex")?;
        let (apex_radius, apex_token) = self.number_token("cone apex radius")?;
        // Negative radii flag an inside-only cone, but only both together: with one
        // negative and one positive, which side is meant is anyone's guess.
        // (Compared, not multiplied: the product of two tiny radii underflows to 0.)
        let mixed = (base_radius < 0.0 && apex_radius > 0.0) || (base_radius > 0.0 && apex_radius < 0.0);
        if mixed {
            let expected = "an apex radius of the same sign as the base radius \
                            (both negative mean inside-only)";
            return Err(self.error(apex_token, expected));
        }
        let no_radius = base_radius == 0.0 && apex_radius == 0.0;
        // Measured in `f32`, unlike `geometry::coincide`: an axis whose squared length
        // underflows `f32` counts as none, since the tracer could not normalize it.
        let scale = base.abs().max(apex.abs()).max_element() as f64;
        let no_axis = ((apex - base).length() as f64) <= DEGENERATE * scale;
        if no_radius || no_axis {
            self.scene.skipped += 1;
            return Ok(());
        }
        self.add_object(Shape::Cone {
            base,
            base_radius: base_radius.abs(),
            apex,
            apex_radius: apex_radius.abs(),
            inside: base_radius < 0.0 || apex_radius < 0.0,
        });
        Ok(())
    }

    fn polygon(&mut self) -> Result<(), SceneError> {
        let n = self.vertex_count()?;
        let mut vertices = Vec::with_capacity(n.min(MAX_PREALLOCATED));
        for _ in 0..n {
            vertices.push(self.vec3("polygon vertex")?);
        }
        if polygon_has_no_area(&vertices) {
            self.scene.skipped += 1;
        } else {
            self.add_object(Shape::Polygon { vertices });
        }
        Ok(())
    }

    /// A patch becomes triangles with vertex normals: one, or a fan (0, i, i+1) when it
    /// has more than three vertices. Degenerate triangles of the fan are skipped alone.
    ///
    /// Normals are stored normalized. When one of a triangle's three normals is zero,
    /// the triangle is kept, flat-shaded (`normals: None`): there is nothing sensible
    /// to interpolate, and the geometry itself is fine. That is not counted as skipped.
    fn patch(&mut self) -> Result<(), SceneError> {
        let n = self.vertex_count()?;
        let mut vertices = Vec::with_capacity(n.min(MAX_PREALLOCATED));
        let mut normals = Vec::with_capacity(n.min(MAX_PREALLOCATED));
        for _ in 0..n {
            vertices.push(self.vec3("patch vertex")?);
            normals.push(self.vec3("patch normal")?);
        }
        for i in 1..n - 1 {
            let corners = [vertices[0], vertices[i], vertices[i + 1]];
            if polygon_has_no_area(&corners) {
                self.scene.skipped += 1;
                continue;
            }
            let normals = unit_normals([normals[0], normals[i], normals[i + 1]]);
            self.add_object(Shape::Triangle { vertices: corners, normals });
        }
        Ok(())
    }

    fn add_object(&mut self, shape: Shape) {
        let material = match self.current_material {
            Some(id) => id,
            None => {
                let id = self.scene.add_material(Material::default());
                self.current_material = Some(id);
                id
            }
        };
        self.scene.objects.push(Object { shape, material });
    }

    // --- Values ---------------------------------------------------------------------

    /// The next token; at the end of the file, an error built from `expected`, which
    /// is a closure so that the message is only formatted when it is needed.
    fn take(&mut self, expected: impl FnOnce() -> String) -> Result<Token<'a>, SceneError> {
        match self.tokens.next() {
            Some(token) => Ok(token),
            None => Err(self.end_error(&expected())),
        }
    }

    fn number(&mut self, what: &str) -> Result<f32, SceneError> {
        Ok(self.number_token(what)?.0)
    }

    /// A finite number, and its token for errors found later; `what` names it in errors.
    fn number_token(&mut self, what: &str) -> Result<(f32, Token<'a>), SceneError> {
        let token = self.take(|| format!("a number ({what})"))?;
        match token.text.parse::<f32>() {
            Ok(x) if x.is_finite() => Ok((x, token)),
            // `nan`, `inf` and overflowing values such as `1e999` parse, but mean nothing here.
            Ok(_) => Err(self.error(token, &format!("a finite number ({what})"))),
            Err(_) => Err(self.error(token, &format!("a number ({what})"))),
        }
    }

    fn vec3(&mut self, what: &str) -> Result<Vec3, SceneError> {
        Ok(Vec3::new(self.number(what)?, self.number(what)?, self.number(what)?))
    }

    fn angle(&mut self) -> Result<f32, SceneError> {
        let (angle, token) = self.number_token("view angle")?;
        if angle > 0.0 && angle < 180.0 {
            Ok(angle)
        } else {
            Err(self.error(token, "a view angle between 0 and 180 degrees"))
        }
    }

    fn hither(&mut self) -> Result<f32, SceneError> {
        let (hither, token) = self.number_token("hither distance")?;
        if hither >= 0.0 { Ok(hither) } else { Err(self.error(token, "a hither distance of at least 0")) }
    }

    fn resolution(&mut self, what: &str) -> Result<u32, SceneError> {
        let expected = || format!("a positive integer ({what})");
        let token = self.take(expected)?;
        match token.text.parse::<u32>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(self.error(token, &expected())),
        }
    }

    fn vertex_count(&mut self) -> Result<usize, SceneError> {
        const EXPECTED: &str = "a vertex count (an integer, at least 3)";
        let token = self.take(|| EXPECTED.to_owned())?;
        match token.text.parse::<usize>() {
            Ok(n) if n >= 3 => Ok(n),
            _ => Err(self.error(token, EXPECTED)),
        }
    }

    // --- Errors ---------------------------------------------------------------------

    fn located(&self, token: Token, message: &str) -> SceneError {
        SceneError::at(self.path, token.line, token.column(), message)
    }

    fn error(&self, found: Token, expected: &str) -> SceneError {
        let message = format!("expected {expected}, found `{}`", shorten(found.text));
        self.located(found, &message)
    }

    fn end_error(&self, expected: &str) -> SceneError {
        let (line, column) = self.tokens.end();
        SceneError::at(self.path, line, column, format!("expected {expected}, found end of file"))
    }

    /// An error at the next token, or at the end of the file when there is none.
    fn error_here(&mut self, expected: &str) -> SceneError {
        match self.tokens.peek() {
            Some(token) => self.error(token, expected),
            None => self.end_error(expected),
        }
    }
}

/// Whether a token is meant as a number (even a bad one), rather than as a keyword.
fn looks_numeric(text: &str) -> bool {
    text.starts_with(|c: char| c.is_ascii_digit() || matches!(c, '+' | '-' | '.')) || text.parse::<f32>().is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Encoding, ShapeCounts};

    /// A complete view block, seven lines long: entities after it start on line 8.
    const VIEW: &str = "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 45\nhither 0.1\nresolution 64 48\n";

    fn parse_str(text: &str) -> Result<Scene, SceneError> {
        parse(text, Path::new("t.nff"))
    }

    fn parse_ok(text: &str) -> Scene {
        parse_str(text).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn hand_written_file_gives_the_exact_scene() {
        let text = "# a comment line\n\
            b 0.1 0.2 0.3   # background\n\
            v\n\
            from\t1 2 3\n\
            at 0  0 0\n\
            up 0 0 1\n\
            angle 30\n\
            hither .5\n\
            resolution 320 240\n\
            \n\
            l 1 0 0\n\
            l 0 1 0 0.5 0.25 1\n\
            s 0 0 0 1\n\
            f 1 0 0 0.8 0.2 1e2 0 1.5\n\
            s 1 2 3 -0.5\n\
            c\n0 0 0 0.5\n0 0 1 0.25\n\
            c 0 0 0 -1 0 0 2 -1\n\
            f 0 1 0 1 0 1 0.5 1.33\n\
            p 4\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n\
            f 1 0 0 0.8 0.2 100 -0 1.5\r\n\
            pp 3\n0 0 0 0 0 1\n1 0 0 0 0 2\n0 1 0 0 0 1\n\
            pp 4\n0 0 0 1 0 0\n1 0 0 1 0 0\n1 1 0 1 0 0\n0 1 0 1 0 0\n";
        let i = nff_light_intensity(2);
        let red = Material {
            name: "f1".into(),
            color: Vec3::X,
            kd: 0.8,
            ks: 0.2,
            shine: 100.0,
            transmittance: 0.0,
            ior: 1.5,
            two_sided: false,
        };
        let green = Material {
            name: "f2".into(),
            color: Vec3::Y,
            kd: 1.0,
            ks: 0.0,
            shine: 1.0,
            transmittance: 0.5,
            ior: 1.33,
            two_sided: false,
        };
        let object = |shape, material| Object { shape, material };
        let (o, x, y, xy) = (Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0));
        let expected = Scene {
            camera: Camera {
                from: Vec3::new(1.0, 2.0, 3.0),
                at: Vec3::ZERO,
                up: Vec3::Z,
                fov_deg: 30.0,
                hither: 0.5,
                width: 320,
                height: 240,
            },
            background: Vec3::new(0.1, 0.2, 0.3),
            ambient: Vec3::splat(NFF_AMBIENT),
            lights: vec![
                PointLight { position: Vec3::X, color: Vec3::splat(i) },
                PointLight { position: Vec3::Y, color: Vec3::new(0.5, 0.25, 1.0) * i },
            ],
            materials: vec![Material::default(), red, green],
            objects: vec![
                object(Shape::Sphere { center: o, radius: 1.0, inside: false }, 0),
                object(Shape::Sphere { center: Vec3::new(1.0, 2.0, 3.0), radius: 0.5, inside: true }, 1),
                object(Shape::Cone { base: o, base_radius: 0.5, apex: Vec3::Z, apex_radius: 0.25, inside: false }, 1),
                object(
                    Shape::Cone {
                        base: o,
                        base_radius: 1.0,
                        apex: Vec3::new(0.0, 0.0, 2.0),
                        apex_radius: 1.0,
                        inside: true,
                    },
                    1,
                ),
                object(Shape::Polygon { vertices: vec![o, x, xy, y] }, 2),
                object(Shape::Triangle { vertices: [o, x, y], normals: Some([Vec3::Z; 3]) }, 1),
                object(Shape::Triangle { vertices: [o, x, xy], normals: Some([Vec3::X; 3]) }, 1),
                object(Shape::Triangle { vertices: [o, xy, y], normals: Some([Vec3::X; 3]) }, 1),
            ],
            encoding: Encoding::Linear,
            skipped: 0,
            warnings: Vec::new(),
        };
        assert_eq!(parse_ok(text), expected);
    }

    #[test]
    fn view_and_lights_may_follow_objects_and_view_keywords_any_order() {
        let scene = parse_ok("s 0 0 0 1\nl 1 1 1\nv resolution 8 8 angle 60 up 0 1 0 at 0 0 0 from 0 0 1\nl 2 2 2\n");
        assert_eq!(scene.lights.len(), 2);
        assert_eq!(scene.camera.width, 8);
        assert_eq!(scene.camera.fov_deg, 60.0);
        // `hither` was left out, as NFF before 2.7 does.
        assert_eq!(scene.camera.hither, 0.0);
        assert_eq!(scene.materials, vec![Material::default()]);
    }

    #[test]
    fn no_lights_still_gives_ambient_and_a_black_default_background() {
        let scene = parse_ok(VIEW);
        assert_eq!(scene.background, Vec3::ZERO);
        assert_eq!(scene.ambient, Vec3::splat(NFF_AMBIENT));
        assert!(scene.objects.is_empty() && scene.materials.is_empty());
    }

    #[test]
    fn identical_fill_lines_share_one_material() {
        let scene = parse_ok(&format!(
            "{VIEW}f 1 1 1 1 0 1 0 1\ns 0 0 0 1\nf 0 0 0 1 0 1 0 1\ns 0 0 0 1\n\
             f 1 1 1 1 -0 1 0 1\ns 0 0 0 1\nf 0 0 0 1 0 1 0 1\n"
        ));
        let names: Vec<_> = scene.materials.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["f1", "f2"]);
        let ids: Vec<_> = scene.objects.iter().map(|o| o.material).collect();
        assert_eq!(ids, [0, 1, 0]);
    }

    #[test]
    fn degenerate_primitives_are_skipped_and_counted() {
        let scene = parse_ok(&format!(
            "{VIEW}s 1 1 1 0\n\
             c 0 0 0 0 0 0 1 0\n\
             c 1 1 1 0.5 1 1 1 0.5\n\
             p 3\n0 0 0\n1 1 1\n2 2 2\n\
             p 4\n5 5 5\n5 5 5\n5 5 5\n5 5 5\n\
             pp 3\n0 0 0 0 0 1\n1 0 0 0 0 1\n3 0 0 0 0 1\n\
             pp 4\n0 0 0 0 0 1\n1 0 0 0 0 1\n2 0 0 0 0 1\n1 1 0 0 0 1\n\
             s 0 0 0 1e-30\n\
             p 3\n0 0 0\n1 0 0\n0 1e-3 0\n"
        ));
        // Dropped: sphere, two cones, two polygons, one patch, and the fan's first triangle.
        assert_eq!(scene.skipped, 7);
        let counts = scene.shape_counts();
        assert_eq!(counts, ShapeCounts { spheres: 1, polygons: 1, patches: 1, ..ShapeCounts::default() });
    }

    #[test]
    fn a_zero_patch_normal_keeps_the_triangle_flat_shaded() {
        let scene = parse_ok(&format!("{VIEW}pp 3\n0 0 0 0 0 1\n1 0 0 0 0 0\n0 1 0 0 0 1\n"));
        assert_eq!(scene.skipped, 0);
        match &scene.objects[..] {
            [Object { shape: Shape::Triangle { normals: None, .. }, .. }] => {}
            other => panic!("expected one flat triangle, got {other:?}"),
        }
    }

    /// Each bad entity (after `VIEW`), and the line and column its error must point at.
    #[rustfmt::skip]
    const BAD: &[(&str, &str, usize, usize)] = &[
        ("nan", "s 0 0 0 nan\n", 8, 9),
        ("inf", "s inf 0 0 1\n", 8, 3),
        ("overflow to inf", "s 0 1e999 0 1\n", 8, 5),
        ("not a number", "b 0.5 0.5 half\n", 8, 11),
        ("cone radii of mixed sign", "c\n0 0 0 1\n0 0 1 -1\n", 10, 7),
        ("cone radii of mixed sign, other way", "c 0 0 0 -1 1 0 0 0.5\n", 8, 18),
        ("cone radii of mixed sign, tiny", "c 0 0 0 1e-30 1 0 0 -1e-30\n", 8, 21),
        ("polygon of 2", "p 2\n0 0 0\n1 0 0\n", 8, 3),
        ("patch of 2", "pp 2\n0 0 0 0 0 1\n1 0 0 0 0 1\n", 8, 4),
        ("vertex count with a fraction", "p 3.5\n", 8, 3),
        ("vertex count negative", "p -3\n", 8, 3),
        ("vertex count a word", "p three\n", 8, 3),
        ("vertex count missing", "p\n", 8, 2),
        ("unknown command", "s 0 0 0 1\nx 1 2 3\n", 9, 1),
        ("too many numbers", "s 0 0 0 1 2\n", 8, 11),
        ("truncated vertex list", "p 4\n0 0 0\n1 0 0\n1 1 0\n", 11, 6),
        ("truncated vertex list, then more", "p 4\n0 0 0\n1 0 0\n1 1\ns 0 0 0 1\n", 12, 1),
        ("truncated patch", "pp 3\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0\n", 11, 6),
        ("truncated fill", "f 1 1 1 0.5 0.5\n", 8, 16),
        ("truncated fill, then more", "f 1 1 1 0.5 0.5 1\ns 0 0 0 1\n", 9, 1),
        ("truncated by a comment", "s 0 0 0 # 1\n", 8, 8),
        ("light colour cut short", "l 1 2 3 1 1\ns 0 0 0 1\n", 9, 1),
        ("second view block", "v\n", 8, 1),
    ];

    /// Whole files whose view block is wrong or missing, with line and column.
    #[rustfmt::skip]
    const BAD_VIEW: &[(&str, &str, usize, usize)] = &[
        ("no view block", "s 0 0 0 1\n", 1, 10),
        ("empty file", "", 1, 1),
        ("no resolution line", "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 45\nhither 0.1\ns 0 0 0 1\n", 7, 1),
        ("no resolution at the end", "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nangle 45\n", 5, 9),
        ("view cut short", "v\nfrom 0 0 5\nat 0 0\n", 3, 7),
        ("no angle", "v\nfrom 0 0 5\nat 0 0 0\nup 0 1 0\nresolution 8 8\nl 1 1 1\n", 6, 1),
        ("resolution zero", "v from 0 0 5 at 0 0 0 up 0 1 0 angle 45 resolution 0 8\n", 1, 52),
        ("resolution fraction", "v from 0 0 5 at 0 0 0 up 0 1 0 angle 45 resolution 8 8.5\n", 1, 54),
        ("resolution negative", "v from 0 0 5 at 0 0 0 up 0 1 0 angle 45 resolution -8 8\n", 1, 52),
        ("resolution nan", "v from 0 0 5 at 0 0 0 up 0 1 0 angle 45 resolution nan 8\n", 1, 52),
        ("angle zero", "v from 0 0 5 at 0 0 0 up 0 1 0 angle 0 resolution 8 8\n", 1, 38),
        ("angle 180", "v from 0 0 5 at 0 0 0 up 0 1 0 angle 180 resolution 8 8\n", 1, 38),
        ("hither negative", "v from 0 0 5 at 0 0 0 up 0 1 0 hither -1 angle 45 resolution 8 8", 1, 39),
        ("at is from", "v from 1 2 3 at 1 2 3 up 0 1 0 angle 45 resolution 8 8\n", 1, 14),
        ("up along the view", "v from 0 0 5 at 0 0 0 up 0 0 2 angle 45 resolution 8 8\n", 1, 23),
        ("up zero", "v from 0 0 5 at 0 0 0 up 0 0 0 angle 45 resolution 8 8\n", 1, 23),
        ("from too far", "v from 3e38 0 0 at -3e38 0 0 up 0 1 0 angle 45 resolution 8 8\n", 1, 3),
        ("at too far", "v from 0 0 5 at 0 0 -2e18 up 0 1 0 angle 45 resolution 8 8\n", 1, 14),
    ];

    #[test]
    fn bad_input_is_reported_at_the_offending_token() {
        let cases = BAD.iter().map(|&(name, body, line, col)| (name, format!("{VIEW}{body}"), line, col));
        let view_cases = BAD_VIEW.iter().map(|&(name, text, line, col)| (name, text.to_owned(), line, col));
        for (name, text, line, col) in cases.chain(view_cases) {
            let error = match parse_str(&text) {
                Ok(_) => panic!("{name}: parsed"),
                Err(e) => e.to_string(),
            };
            let prefix = format!("t.nff:{line}:{col}: expected ");
            assert!(error.starts_with(&prefix), "{name}: {error:?} does not start with {prefix:?}");
        }
    }

    #[test]
    fn error_messages_say_what_was_expected_and_found() {
        let message = |body: &str| parse_str(&format!("{VIEW}{body}")).unwrap_err().message;
        assert_eq!(message("x 1 2 3"), "expected one of v, b, l, f, c, s, p, pp, found `x`");
        assert_eq!(message("s 0 0 0 nan"), "expected a finite number (sphere radius), found `nan`");
        assert_eq!(message("p 2"), "expected a vertex count (an integer, at least 3), found `2`");
        assert_eq!(message("f 1 1"), "expected a number (fill colour), found end of file");
        assert_eq!(parse_str("s 0 0 0 1").unwrap_err().message, "expected a view block (v), found end of file");
        let long = "y".repeat(100);
        assert_eq!(message(&long), format!("expected one of v, b, l, f, c, s, p, pp, found `{}…`", &long[..16]));
        // A byte-order mark is no token; an invisible character is shown.
        assert!(parse_str(&format!("\u{feff}{VIEW}")).is_ok());
        assert_eq!(message("\u{200b}s 0 0 0 1"), "expected one of v, b, l, f, c, s, p, pp, found `\\u{200b}s`");
    }

    #[test]
    fn shapes_whose_bounds_overflow_f32_are_refused_at_their_line() {
        // Each panicked in the BVH's build: bounds past f32's range, or whose area is.
        for (body, reaching) in [
            ("s -3.4e38 0 0 3.4e38", "6.8e38"),
            ("s 1e30 1e30 1e30 1e30", "2.0e30"),
            ("s 0 0 0 1e19", "1.0e19"),
            ("c 0 0 0 1e19 0 1 0 1", "1.0e19"),
            ("p 3 0 0 0 2e18 0 0 0 2e18 0", "2.0e18"),
        ] {
            let e = parse_str(&format!("{VIEW}s 0 0 0 1\n{body}\n")).unwrap_err();
            assert_eq!(e.location.as_ref().map(|l| (l.line, l.column)), Some((9, 1)), "{body}");
            assert!(e.message.contains("within 1e18 of the origin (crescendo traces in f32)"), "{e}");
            assert!(e.message.ends_with(&format!("found one reaching {reaching}")), "{e}");
        }
        // Far but within reach: read, as today.
        assert_eq!(parse_ok(&format!("{VIEW}s 1e17 0 0 1\n")).objects.len(), 1);
    }

    #[test]
    fn columns_count_characters_not_bytes() {
        let line = "é\tß token";
        let token = Token { text: &line[line.find("token").unwrap()..], line_text: line, line: 1 };
        assert_eq!(token.column(), 5);
        let error = parse_str(&format!("{VIEW}s 0 0 0 1 # é\nl 1 1 1 é")).unwrap_err();
        assert_eq!(error.location.map(|l| (l.line, l.column)), Some((9, 9)));
    }

    /// Cuts and corrupts a valid file everywhere: every outcome must be a result, not a panic.
    #[test]
    fn truncated_or_corrupted_input_never_panics() {
        let text = format!(
            "{VIEW}l 1 2 3 1 1 1\nf 1 0 0 1 0 1 0 1\ns 0 0 0 -1\nc 0 0 0 1 0 0 1 1\n\
             p 3\n0 0 0\n1 0 0\n0 1 0\npp 4\n0 0 0 0 0 1\n1 0 0 0 0 1\n1 1 0 0 0 1\n0 1 0 0 0 1\n"
        );
        for (cut, _) in text.char_indices() {
            let _ = parse_str(&text[..cut]);
        }
        let junk = ["", " ", "\n", "#", "-", "1e999", "nan", "é", "p", "0", ".", "4294967296"];
        let mut state = 12345u32;
        for _ in 0..3000 {
            state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let at = (state as usize >> 4) % text.len();
            let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
            let with = junk[(state as usize >> 20) % junk.len()];
            let _ = parse_str(&format!("{}{}{}", &text[..at], with, &text[at..]));
        }
    }
}
