//! The native TOML format: what a scene parses to, and where bad input is reported.
use crescendo_scene::{Encoding, Material, PointLight, Scene, Shape, native};
use glam::Vec3;
use std::path::{Path, PathBuf};

const PATH: &str = "scenes/test.toml";

fn parse(text: &str) -> Scene {
    native::parse(text, Path::new(PATH)).unwrap_or_else(|e| panic!("{e}"))
}

fn error(text: &str) -> String {
    match native::parse(text, Path::new(PATH)) {
        Ok(_) => panic!("parsed, but should not have:\n{text}"),
        Err(e) => e.to_string(),
    }
}

/// The error must be `scenes/test.toml:<line>:<col>: expected …, found …` and mention `needle`.
fn assert_error(text: &str, line: usize, needle: &str) {
    let message = error(text);
    let prefix = format!("{PATH}:{line}:");
    let rest = message.strip_prefix(&prefix).unwrap_or_else(|| panic!("not at line {line}: {message}"));
    let (column, rest) = rest.split_once(':').unwrap_or_else(|| panic!("no column: {message}"));
    assert!(column.parse::<usize>().is_ok_and(|c| c >= 1), "bad column: {message}");
    assert!(rest.starts_with(" expected "), "not `expected …`: {message}");
    assert!(rest.contains(", found "), "no `found …`: {message}");
    assert!(message.contains(needle), "{message:?} does not mention {needle:?}");
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).abs().max_element() < 1e-5
}

const CAMERA: &str = "[camera]\nfrom = [0, 0, 5]\nat = [0, 0, 0]\nfov = 40\nsize = [64, 48]\n";

/// `CAMERA` plus a `default` material: a valid start for shapes without `material`.
fn with_camera(rest: &str) -> String {
    format!("{CAMERA}[materials.default]\n{rest}")
}

// --- What a good scene becomes -------------------------------------------------

const SMALL: &str = r#"
[camera]
from = [0, 2, 8]
at = [0, 0.5, 0]
fov = 40
size = [640, 480]

[image]
background = [0.1, 0.1, 0.15]
ambient = [0.05, 0.05, 0.05]

[materials.red]
color = [0.8, 0.1, 0.1]
kd = 0.7
ks = 0.3
shine = 30

[materials.glass]
transmittance = 0.9
ior = 1.5
two_sided = true

[[lights]]
position = [5, 10, 5]
color = [1, 0.5, 0.25]

[[lights]]
corner = [-1, 5, -1]
edge_u = [2, 0, 0]
edge_v = [0, 0, 3]
samples = [2, 3]
color = [6, 12, 18]

[[spheres]]
center = [0, 1, 0]
radius = 1
material = "red"

[[spheres]]
center = [2, 1, 0]
radius = 0.5
material = "glass"
inside = true

[[cylinders]]
base = [0, 0, 0]
apex = [0, 2, 0]
radius = 0.25
material = "red"

[[cones]]
base = [1, 0, 0]
base_radius = 0.5
apex = [1, 1, 0]
apex_radius = 0
material = "glass"

[[polygons]]
vertices = [[-5, 0, -5], [-5, 0, 5], [5, 0, 5], [5, 0, -5]]
material = "red"
"#;

#[test]
fn camera_and_image_take_the_given_values_and_defaults() {
    let scene = parse(SMALL);
    let c = &scene.camera;
    assert_eq!((c.from, c.at, c.up), (Vec3::new(0.0, 2.0, 8.0), Vec3::new(0.0, 0.5, 0.0), Vec3::Y));
    assert_eq!((c.fov_deg, c.hither, c.width, c.height), (40.0, 0.0, 640, 480));
    assert_eq!(scene.background, Vec3::new(0.1, 0.1, 0.15));
    assert_eq!(scene.ambient, Vec3::splat(0.05));
    assert_eq!(scene.encoding, Encoding::Srgb, "native scenes default to sRGB");
    assert_eq!(scene.skipped, 0);
}

#[test]
fn materials_are_named_and_unset_parameters_take_the_defaults() {
    let scene = parse(SMALL);
    let find = |name: &str| scene.materials.iter().find(|m| m.name == name).expect(name).clone();
    let red = Material {
        name: "red".into(),
        color: Vec3::new(0.8, 0.1, 0.1),
        kd: 0.7,
        ks: 0.3,
        shine: 30.0,
        ..Material::default()
    };
    assert_eq!(find("red"), red);
    let glass = Material { name: "glass".into(), transmittance: 0.9, ior: 1.5, two_sided: true, ..Material::default() };
    assert_eq!(find("glass"), glass);
    assert_eq!(scene.materials.len(), 2);
}

#[test]
fn an_area_light_becomes_a_grid_of_points_at_cell_centres_sharing_its_colour() {
    let scene = parse(SMALL);
    assert_eq!(scene.lights.len(), 1 + 2 * 3);
    assert_eq!(scene.lights[0], PointLight { position: Vec3::new(5.0, 10.0, 5.0), color: Vec3::new(1.0, 0.5, 0.25) });
    let area = &scene.lights[1..];
    for light in area {
        assert!(close(light.color, Vec3::new(1.0, 2.0, 3.0)), "{light:?}");
    }
    // Along edge_u first; the cells are 1 x 1, from the corner at (-1, 5, -1).
    let expected = [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5), (-0.5, 1.5), (0.5, 1.5)];
    for (light, (x, z)) in area.iter().zip(expected) {
        assert!(close(light.position, Vec3::new(x, 5.0, z)), "{light:?} is not at ({x}, 5, {z})");
    }
    let total: Vec3 = area.iter().map(|l| l.color).sum();
    assert!(close(total, Vec3::new(6.0, 12.0, 18.0)));
}

#[test]
fn shapes_become_objects_with_their_materials() {
    let scene = parse(SMALL);
    let material = |name: &str| scene.materials.iter().position(|m| m.name == name).unwrap() as u32;
    let shapes: Vec<(&Shape, u32)> = scene.objects.iter().map(|o| (&o.shape, o.material)).collect();
    assert_eq!(shapes.len(), 5);
    assert_eq!(shapes[0], (&Shape::Sphere { center: Vec3::Y, radius: 1.0, inside: false }, material("red")));
    assert_eq!(
        shapes[1],
        (&Shape::Sphere { center: Vec3::new(2.0, 1.0, 0.0), radius: 0.5, inside: true }, material("glass"))
    );
    let cylinder = Shape::Cone {
        base: Vec3::ZERO,
        base_radius: 0.25,
        apex: Vec3::new(0.0, 2.0, 0.0),
        apex_radius: 0.25,
        inside: false,
    };
    assert_eq!(shapes[2], (&cylinder, material("red")));
    let cone = Shape::Cone {
        base: Vec3::X,
        base_radius: 0.5,
        apex: Vec3::new(1.0, 1.0, 0.0),
        apex_radius: 0.0,
        inside: false,
    };
    assert_eq!(shapes[3], (&cone, material("glass")));
    let Shape::Polygon { vertices } = shapes[4].0 else { panic!("{:?}", shapes[4]) };
    assert_eq!(vertices.len(), 4);
    assert_eq!(vertices[1], Vec3::new(-5.0, 0.0, 5.0));
}

#[test]
fn optional_keys_have_their_documented_defaults() {
    let scene = parse(&with_camera(
        "[image]\nencoding = \"linear\"\n[[lights]]\nposition = [1, 2, 3]\n[[spheres]]\ncenter = [0, 0, 0]\nradius = 1\n",
    ));
    assert_eq!(scene.encoding, Encoding::Linear);
    assert_eq!(scene.background, Vec3::ZERO);
    assert_eq!(scene.ambient, Vec3::ZERO);
    assert_eq!(scene.lights[0].color, Vec3::ONE);
    assert_eq!(scene.materials, vec![Material::default()], "[materials.default] with nothing set");
    assert_eq!(scene.objects[0].material, 0, "a shape without `material` gets `default`");

    let scene =
        parse("[camera]\nfrom = [0, 0, 5]\nat = [0, 0, 0]\nup = [1, 0, 0]\nfov = 30\nsize = [8, 8]\nhither = 0.5\n");
    assert_eq!((scene.camera.up, scene.camera.hither), (Vec3::X, 0.5));
    assert!(scene.objects.is_empty() && scene.lights.is_empty());
}

#[test]
fn inline_tables_and_arrays_of_tables_are_the_same() {
    // Top-level keys must come before the first table in TOML.
    let inline = format!("spheres = [{{ center = [0, 0, 0], radius = 1 }}]\n{}", with_camera(""));
    let tables = with_camera("[[spheres]]\ncenter = [0, 0, 0]\nradius = 1\n");
    assert_eq!(parse(&inline).objects, parse(&tables).objects);
}

// --- Where bad input is reported -------------------------------------------------

#[test]
fn a_missing_camera_is_an_error() {
    assert_error("[image]\nambient = [0, 0, 0]\n", 1, "[camera]");
    assert_error("", 1, "[camera]");
}

#[test]
fn missing_camera_keys_are_reported_at_the_camera_table() {
    assert_error("# a comment\n[camera]\nfrom = [0, 0, 5]\nat = [0, 0, 0]\nsize = [64, 48]\n", 2, "`fov`");
    assert_error("\n\n[camera]\nfrom = [0, 0, 5]\nat = [0, 0, 0]\nfov = 40\n", 3, "`size`");
    assert_error("[camera]\nat = [0, 0, 0]\nfov = 40\nsize = [64, 48]\n", 1, "`from`");
}

#[test]
fn unknown_keys_are_errors_at_the_key() {
    assert_error(&format!("{CAMERA}fvo = 3\n"), 6, "unknown key `fvo`");
    assert_error(&format!("frob = 1\n{CAMERA}"), 1, "unknown key `frob`");
    assert_error(&with_camera("kdd = 1\n"), 7, "unknown key `kdd`");
    assert_error(&with_camera("[[spheres]]\ncenter = [0, 0, 0]\nradius = 1\nradius2 = 1\n"), 10, "`radius2`");
    assert_error(&with_camera("[[lightz]]\nposition = [0, 0, 0]\n"), 7, "`lightz`");
}

#[test]
fn bad_values_are_errors_at_the_value() {
    let camera = |fov: &str| format!("[camera]\nfrom = [0, 0, 5]\nat = [0, 0, 0]\nfov = {fov}\nsize = [64, 48]\n");
    assert_error(&camera("nan"), 4, "finite");
    assert_error(&camera("inf"), 4, "finite");
    assert_error(&camera("1e300"), 4, "finite");
    assert_error(&camera("180"), 4, "between 0 and 180");
    assert_error(&camera("\"wide\""), 4, "found string");
    assert_error("[camera]\nfrom = [0, 0]\nat = [0, 0, 0]\nfov = 40\nsize = [64, 48]\n", 2, "3 numbers");
    assert_error("[camera]\nfrom = [0, 0, 5, 1]\nat = [0, 0, 0]\nfov = 40\nsize = [64, 48]\n", 2, "found 4 numbers");
    assert_error("[camera]\nfrom = [0, 0, 5]\nat = [0, 0, 0]\nfov = 40\nsize = [64, 0]\n", 5, "positive");
    assert_error(&format!("{CAMERA}[image]\nencoding = \"rgb\"\n"), 7, "`srgb` or `linear`");
    assert_error(&format!("{CAMERA}[image]\nambient = [0, -1, 0]\n"), 7, "non-negative");
    assert_error(&with_camera("ior = 0\n"), 7, "positive");
    assert_error(&with_camera("shine = -inf\n"), 7, "finite");
}

#[test]
fn the_camera_needs_a_view_direction_and_a_usable_up() {
    assert_error("[camera]\nfrom = [1, 2, 3]\nat = [1, 2, 3]\nfov = 40\nsize = [4, 4]\n", 3, "`at` to differ");
    assert_error("[camera]\nfrom = [0, 5, 0]\nat = [0, 0, 0]\nfov = 40\nsize = [4, 4]\n", 1, "`up`");
    assert_error("[camera]\nfrom = [0, 0, 5]\nat = [0, 0, 0]\nup = [0, 0, 2]\nfov = 40\nsize = [4, 4]\n", 4, "`up`");
}

#[test]
fn spheres_need_a_positive_radius() {
    assert_error(&with_camera("[[spheres]]\ncenter = [0, 0, 0]\nradius = -1\n"), 9, "positive number, found -1");
    assert_error(&with_camera("[[spheres]]\ncenter = [0, 0, 0]\nradius = 0\n"), 9, "positive number, found 0");
    assert_error(&with_camera("[[spheres]]\ncenter = [0, 0, 0]\n"), 7, "`radius`");
}

#[test]
fn cylinders_and_cones_need_an_axis_and_a_radius() {
    let cylinder = "[[cylinders]]\nbase = [0, 0, 0]\napex = [0, 0, 0]\nradius = 1\n";
    assert_error(&with_camera(cylinder), 9, "`apex` apart from `base`");
    let cone = "[[cones]]\nbase = [0, 0, 0]\nbase_radius = 0\napex = [0, 1, 0]\napex_radius = 0\n";
    assert_error(&with_camera(cone), 7, "non-zero");
}

#[test]
fn polygons_need_three_vertices_and_an_area() {
    assert_error(&with_camera("[[polygons]]\nvertices = [[0, 0, 0], [1, 0, 0]]\n"), 8, "at least 3 vertices, found 2");
    let collinear = "[[polygons]]\n\nvertices = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]\n";
    assert_error(&with_camera(collinear), 9, "collinear");
    assert_error(&with_camera("[[polygons]]\nvertices = [[0, 0, 0], [1, 0, nan], [2, 1, 0]]\n"), 8, "finite");
}

#[test]
fn an_unknown_material_is_reported_at_the_shape_s_material_value() {
    let text = format!("{CAMERA}[materials.red]\n[[spheres]]\ncenter = [0, 0, 0]\nradius = 1\nmaterial = \"blue\"\n");
    assert_error(&text, 10, "expected a material defined in [materials], found `blue`");
    let message = error(&text);
    assert!(message.starts_with(&format!("{PATH}:10:12: ")), "{message}");
}

#[test]
fn a_shape_without_material_needs_a_default_material() {
    let text = format!("{CAMERA}\n[[spheres]]\ncenter = [0, 0, 0]\nradius = 1\n");
    assert_error(&text, 7, "[materials.default]");
}

#[test]
fn lights_must_be_one_kind_or_the_other() {
    assert_error(&format!("{CAMERA}[[lights]]\ncolor = [1, 1, 1]\n"), 6, "found neither");
    assert_error(&format!("{CAMERA}[[lights]]\nposition = [0, 0, 0]\ncorner = [0, 0, 0]\n"), 6, "found keys of both");
    let partial = "[[lights]]\ncorner = [0, 0, 0]\nedge_u = [1, 0, 0]\nsamples = [2, 2]\n";
    assert_error(&format!("{CAMERA}{partial}"), 6, "`edge_v`");
    let parallel = "[[lights]]\ncorner = [0, 0, 0]\nedge_u = [1, 0, 0]\nedge_v = [2, 0, 0]\nsamples = [2, 2]\n";
    assert_error(&format!("{CAMERA}{parallel}"), 6, "parallel");
    let huge = "[[lights]]\ncorner = [0, 0, 0]\nedge_u = [1, 0, 0]\nedge_v = [0, 1, 0]\nsamples = [100, 100]\n";
    assert_error(&format!("{CAMERA}{huge}"), 10, "at most 4096");
}

#[test]
fn toml_syntax_errors_are_located() {
    assert_error("[camera\n", 1, "expected `]`");
    assert_error(&format!("{CAMERA}fov = 41\n"), 6, "each key once");
    assert_error(&format!("{CAMERA}[image]\nbackground = [0, 0, 0\n"), 7, "expected");
}

#[test]
fn columns_count_characters_not_bytes() {
    // "é" is two bytes in UTF-8: `-1` is at character 42 of the line, byte 43.
    let sphere = "spheres = [{ material = \"café\", radius = -1, center = [0, 0, 0] }]\n";
    let message = error(&format!("{sphere}{CAMERA}[materials.\"café\"]\n"));
    assert!(message.starts_with(&format!("{PATH}:1:42: expected a positive number")), "{message}");
}

#[test]
fn truncated_files_give_located_errors() {
    let text = std::fs::read_to_string(scenes_dir().join("showcase.toml")).unwrap();
    let mut errors = 0;
    for cut in (0..text.len()).step_by(37).filter(|&cut| text.is_char_boundary(cut)) {
        // A cut between two tables may leave a whole scene; any other is an error
        // of the usual form, at its place in the file.
        if let Err(e) = native::parse(&text[..cut], Path::new(PATH)) {
            let message = e.to_string();
            assert!(
                message.starts_with(&format!("{PATH}:")) && message.contains(": expected "),
                "cut at {cut}: {message}"
            );
            errors += 1;
        }
    }
    assert!(errors > 0, "the cuts found no error");
}

// --- Meshes ----------------------------------------------------------------------

/// A unit square in the xy plane as two triangles with normals along +z, plus a
/// degenerate triangle, using two MTL materials.
const SQUARE_OBJ: &str = "\
# a square
mtllib square.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
vn 0 0 1
usemtl matte
f 1//1 2//1 3//1
usemtl shiny
f 1//1 3//1 4//1
f 1//1 2//1 5//1
";

const SQUARE_MTL: &str = "\
newmtl matte
Kd 0.5 0.25 0.125

newmtl shiny
Kd 0.2 0.2 0.2
Ks 0.1 0.6 0.3
Ns 80
d 0.25
Ni 1.33
";

struct Dir {
    dir: tempfile::TempDir,
}

impl Dir {
    fn new(files: &[(&str, &str)]) -> Dir {
        let dir = tempfile::tempdir().unwrap();
        for (name, text) in files {
            std::fs::write(dir.path().join(name), text).unwrap();
        }
        Dir { dir }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn scene(&self, text: &str) -> Result<Scene, String> {
        std::fs::write(self.path("scene.toml"), text).unwrap();
        crescendo_scene::load(&self.path("scene.toml")).map_err(|e| e.to_string())
    }
}

fn mesh_scene(mesh: &str) -> String {
    format!("{CAMERA}\n[[meshes]]\n{mesh}\n")
}

/// A mesh triangle: vertices, normals, material name.
type Triangle<'a> = ([Vec3; 3], Option<[Vec3; 3]>, &'a str);

fn triangles(scene: &Scene) -> Vec<Triangle<'_>> {
    let name = |id: u32| scene.materials[id as usize].name.as_str();
    let triangle = |o: &crescendo_scene::Object| match &o.shape {
        Shape::Triangle { vertices, normals } => (*vertices, *normals, name(o.material)),
        other => panic!("not a triangle: {other:?}"),
    };
    scene.objects.iter().map(triangle).collect()
}

#[test]
fn a_mesh_brings_its_mtl_materials_mapped_onto_whitted_parameters() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", SQUARE_MTL)]);
    let scene = dir.scene(&mesh_scene("file = \"square.obj\"")).unwrap();
    assert_eq!(scene.skipped, 1, "the degenerate triangle");
    let t = triangles(&scene);
    assert_eq!(t.len(), 2);
    assert_eq!((t[0].2, t[1].2), ("square.matte", "square.shiny"));
    let matte = &scene.materials[scene.objects[0].material as usize];
    assert_eq!(
        *matte,
        Material { name: "square.matte".into(), color: Vec3::new(0.5, 0.25, 0.125), kd: 1.0, ..Material::default() }
    );
    let shiny = &scene.materials[scene.objects[1].material as usize];
    assert_eq!((shiny.color, shiny.kd, shiny.ks, shiny.shine), (Vec3::splat(0.2), 1.0, 0.6, 80.0));
    assert_eq!((shiny.transmittance, shiny.ior, shiny.two_sided), (0.75, 1.33, false));
}

#[test]
fn a_mesh_transform_scales_rotates_then_translates_and_turns_normals() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", SQUARE_MTL)]);
    // Scale by 2, turn +z to +y (90 degrees about -x... i.e. -90 about +x), move up 1.
    let mesh = "file = \"square.obj\"\ntransform = { scale = 2, rotate = [1, 0, 0, -90], translate = [0, 1, 0] }";
    let scene = dir.scene(&mesh_scene(mesh)).unwrap();
    let (vertices, normals, _) = triangles(&scene)[0];
    let expected = [Vec3::new(0.0, 1.0, 0.0), Vec3::new(2.0, 1.0, 0.0), Vec3::new(2.0, 1.0, -2.0)];
    for (v, e) in vertices.iter().zip(expected) {
        assert!(close(*v, e), "{vertices:?}");
    }
    for n in normals.expect("smooth by default") {
        assert!(close(n, Vec3::Y), "{normals:?}");
    }

    // A non-uniform scale turns normals by the inverse transpose: a plane x + y = 1
    // scaled by 2 in x becomes x / 2 + y = 1, whose normal is along (1, 2, 0).
    let slanted = "v 1 0 0\nv 0 1 0\nv 1 0 1\nvn 1 1 0\nf 1//1 2//1 3//1\n";
    let dir = Dir::new(&[("slanted.obj", slanted)]);
    let scene = dir
        .scene(
            &mesh_scene("file = \"slanted.obj\"\nmaterial = \"m\"\ntransform = { scale = [2, 1, 1] }")
                .replace("[[meshes]]", "[materials.m]\n[[meshes]]"),
        )
        .unwrap();
    let (_, normals, _) = triangles(&scene)[0];
    assert!(close(normals.unwrap()[0], Vec3::new(1.0, 2.0, 0.0).normalize()), "{normals:?}");
}

#[test]
fn a_mirroring_transform_keeps_front_faces_in_front() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", SQUARE_MTL)]);
    let scene = dir.scene(&mesh_scene("file = \"square.obj\"\ntransform = { scale = [-1, 1, 1] }")).unwrap();
    let ([a, b, c], normals, _) = triangles(&scene)[0];
    let geometric = (b - a).cross(c - a).normalize();
    assert!(close(geometric, Vec3::Z), "winding gives {geometric}");
    assert!(close(normals.unwrap()[0], Vec3::Z));
}

#[test]
fn smooth_false_drops_the_vertex_normals() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", SQUARE_MTL)]);
    let scene = dir.scene(&mesh_scene("file = \"square.obj\"\nsmooth = false")).unwrap();
    assert!(triangles(&scene).iter().all(|t| t.1.is_none()));
}

#[test]
fn mesh_materials_follow_the_documented_precedence() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", SQUARE_MTL)]);
    let head = "[materials.red]\ncolor = [1, 0, 0]\n[materials.blue]\ncolor = [0, 0, 1]\n";
    let names = |mesh: &str| {
        let scene = dir.scene(&format!("{CAMERA}{head}[[meshes]]\nfile = \"square.obj\"\n{mesh}\n")).unwrap();
        triangles(&scene).iter().map(|t| t.2.to_owned()).collect::<Vec<_>>()
    };
    assert_eq!(names("material = \"red\""), ["red", "red"], "`material` overrides the MTL");
    assert_eq!(names("materials = { shiny = \"blue\" }"), ["square.matte", "blue"], "`materials` overrides by name");
    assert_eq!(names("material = \"red\"\nmaterials = { shiny = \"blue\" }"), ["red", "blue"]);
    let scene = dir.scene(&format!("{CAMERA}{head}[[meshes]]\nfile = \"square.obj\"\ntwo_sided = true\n")).unwrap();
    assert!(scene.materials.iter().filter(|m| m.name.starts_with("square.")).all(|m| m.two_sided));
    assert!(scene.materials.iter().filter(|m| !m.name.starts_with("square.")).all(|m| !m.two_sided));
}

#[test]
fn two_meshes_from_one_file_share_its_materials() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", SQUARE_MTL)]);
    let text = format!(
        "{CAMERA}[[meshes]]\nfile = \"square.obj\"\n[[meshes]]\nfile = \"square.obj\"\ntransform = {{ translate = [3, 0, 0] }}\n"
    );
    let scene = dir.scene(&text).unwrap();
    assert_eq!(scene.objects.len(), 4);
    assert_eq!(scene.materials.len(), 2);
}

#[test]
fn a_missing_mtl_falls_back_to_the_default_material_or_is_an_error() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ)]);
    let scene = dir.scene(&format!("{CAMERA}[materials.default]\n[[meshes]]\nfile = \"square.obj\"\n")).unwrap();
    assert!(triangles(&scene).iter().all(|t| t.2 == "default"));

    let message = dir.scene(&mesh_scene("file = \"square.obj\"")).unwrap_err();
    let at = format!("{}:8:8: expected a material for the faces of `", dir.path("scene.toml").display());
    assert!(message.starts_with(&at), "{message}");
    assert!(message.contains("`matte`, which no MTL library defines"), "{message}");
}

#[test]
fn a_missing_mtl_is_a_warning_in_the_scene() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ)]);
    let scene = dir.scene(&format!("{CAMERA}[materials.default]\n[[meshes]]\nfile = \"square.obj\"\n")).unwrap();
    let [warning] = &scene.warnings[..] else { panic!("expected one warning, got {:?}", scene.warnings) };
    let obj = dir.path("square.obj").display().to_string();
    assert!(warning.starts_with(&format!("{obj}: material library not read: ")), "{warning}");
    assert!(warning.contains("square.mtl"), "{warning}");

    // With the library there, or with a `material` that means it is not read, none.
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", SQUARE_MTL)]);
    assert_eq!(dir.scene(&mesh_scene("file = \"square.obj\"")).unwrap().warnings, Vec::<String>::new());
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ)]);
    let text = format!("{CAMERA}[materials.m]\n[[meshes]]\nfile = \"square.obj\"\nmaterial = \"m\"\n");
    assert_eq!(dir.scene(&text).unwrap().warnings, Vec::<String>::new());
}

#[test]
fn faces_without_usemtl_need_a_material() {
    let dir = Dir::new(&[("tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")]);
    let message = dir.scene(&mesh_scene("file = \"tri.obj\"")).unwrap_err();
    assert!(message.contains("before any `usemtl`"), "{message}");
    let scene =
        dir.scene(&format!("{CAMERA}[materials.grey]\n[[meshes]]\nfile = \"tri.obj\"\nmaterial = \"grey\"\n")).unwrap();
    assert_eq!(triangles(&scene)[0].2, "grey");
    assert_eq!(triangles(&scene)[0].1, None, "no normals in the file");
}

#[test]
fn a_gzipped_obj_reads_like_a_plain_one() {
    use std::io::Write;
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(SQUARE_OBJ.as_bytes()).unwrap();
    let dir = Dir::new(&[("square.mtl", SQUARE_MTL)]);
    std::fs::write(dir.path("square.obj.gz"), gz.finish().unwrap()).unwrap();
    let scene = dir.scene(&mesh_scene("file = \"square.obj.gz\"")).unwrap();
    assert_eq!(triangles(&scene).len(), 2);
    assert_eq!(triangles(&scene)[1].2, "square.shiny", "the stem drops `.obj.gz`");
}

#[test]
fn a_missing_mesh_file_is_reported_at_the_file_key() {
    let dir = Dir::new(&[]);
    let message = dir
        .scene(
            &mesh_scene("material = \"x\"\nfile = \"nowhere.obj\"").replace("[[meshes]]", "[materials.x]\n[[meshes]]"),
        )
        .unwrap_err();
    let at = format!("{}:10:8: expected a readable mesh file, found ", dir.path("scene.toml").display());
    assert!(message.starts_with(&at), "{message}");
    assert!(message.contains("nowhere.obj") && message.contains("os error"), "{message}");
    let message = dir.scene(&mesh_scene("file = \"mesh.ply\"")).unwrap_err();
    assert!(message.contains(":8:8: expected an `.obj` or `.obj.gz` file, found `mesh.ply`"), "{message}");
}

#[test]
fn a_bad_obj_is_reported_in_the_obj_at_its_line() {
    let cases = [
        ("v 0 0 0\nv 1 0 0\nv 0 x 0\n", 3, "`v x y z`"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0\nf 1 2 3\n", 4, "`vn x y z`"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 a\n", 4, "`f`"),
        // tobj only notices a bad index when it assembles the mesh at the end.
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\nf 1 2 3\n", 5, "defined before them"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", 4, "defined before them"),
        // A normal counted back past the first one (tobj would overflow on it).
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//-2\n", 5, "defined before them"),
    ];
    for (obj, line, needle) in cases {
        let dir = Dir::new(&[("bad.obj", obj)]);
        let message = dir.scene(&format!("{CAMERA}[materials.default]\n[[meshes]]\nfile = \"bad.obj\"\n")).unwrap_err();
        let at = format!("{}:{line}:1: expected ", dir.path("bad.obj").display());
        assert!(message.starts_with(&at), "{message}\nexpected it to start with {at}");
        assert!(message.contains(needle) && message.contains(", found `"), "{message}");
    }
}

#[test]
fn a_bad_mtl_is_reported_in_the_mtl_at_its_line() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", "newmtl matte\nKd 0.5 x 0.1\n")]);
    let message = dir.scene(&mesh_scene("file = \"square.obj\"")).unwrap_err();
    let at = format!("{}:2:1: expected a valid MTL statement, found `Kd 0.5 x 0.1`", dir.path("square.mtl").display());
    assert!(message.starts_with(&at), "{message}");

    let dir =
        Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", "newmtl matte\nKd 1 1 1\n\nnewmtl shiny\nNs nan\n")]);
    let message = dir.scene(&mesh_scene("file = \"square.obj\"")).unwrap_err();
    assert!(message.starts_with(&format!("{}:4:1: expected finite", dir.path("square.mtl").display())), "{message}");
}

#[test]
fn bad_mesh_keys_are_errors_at_the_value() {
    let dir = Dir::new(&[("square.obj", SQUARE_OBJ), ("square.mtl", SQUARE_MTL)]);
    let at = |line: usize| format!("{}:{line}:", dir.path("scene.toml").display());
    for (mesh, line, needle) in [
        ("file = \"square.obj\"\ntransform = { scale = 0 }", 9, "non-zero"),
        ("file = \"square.obj\"\ntransform = { scale = [1, 2] }", 9, "non-zero"),
        ("file = \"square.obj\"\ntransform = { rotate = [0, 0, 0, 90] }", 9, "non-zero axis"),
        ("file = \"square.obj\"\ntransform = { rotation = [0, 1, 0, 90] }", 9, "unknown key `rotation`"),
        ("file = \"square.obj\"\nmaterial = \"nope\"", 9, "found `nope`"),
        ("file = \"square.obj\"\nmaterials = { shiny = \"nope\" }", 9, "found `nope`"),
    ] {
        let message = dir.scene(&mesh_scene(mesh)).unwrap_err();
        assert!(message.starts_with(&at(line)) && message.contains(needle), "{message}");
    }
}

// --- The example scenes ----------------------------------------------------------

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes")
}

#[test]
fn the_showcase_is_self_contained_and_complete() {
    let text = std::fs::read_to_string(scenes_dir().join("showcase.toml")).unwrap();
    // The binary embeds it, so it is parsed from a path that has no directory.
    let scene = native::parse(&text, Path::new("<built-in>")).unwrap_or_else(|e| panic!("{e}"));
    let counts = scene.shape_counts();
    assert_eq!(counts.polygons, 64, "an 8 x 8 checkerboard");
    assert!(counts.spheres >= 4);
    assert_eq!(counts.triangles + counts.patches, 0, "no meshes: nothing to find next to the binary");
    assert!(scene.materials.iter().any(|m| m.is_transmitting()));
    assert!(scene.materials.iter().any(|m| m.ks >= 0.5));
    assert!(scene.lights.len() > 2, "point lights and an area light");
    assert_eq!((scene.camera.width, scene.camera.height), (640, 480));
    assert_eq!(scene.encoding, Encoding::Srgb);
}

#[test]
fn the_paper_scene_has_27_lights() {
    let scene = native::load(&scenes_dir().join("paper-27-lights.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scene.lights.len(), 27);
    assert_eq!((scene.camera.width, scene.camera.height), (512, 512));
    assert!(scene.materials.iter().any(|m| m.is_transmitting()));
    assert!(scene.materials.iter().any(|m| m.ks >= 0.5));
}

#[test]
fn the_teapot_scene_reads_spd_s_obj_teapot() {
    let scene = crescendo_scene::load(&scenes_dir().join("teapot-mesh.toml")).unwrap_or_else(|e| panic!("{e}"));
    let counts = scene.shape_counts();
    // SPD's teapot: 2256 smooth triangles, and 36 board squares as flat triangle pairs.
    assert_eq!((counts.patches, counts.triangles, counts.polygons), (2256, 72, 1), "{counts:?}");
    assert_eq!(scene.skipped, 0);
    let glaze = scene.materials.iter().find(|m| m.name == "glaze").unwrap();
    assert!(glaze.two_sided);
    // The teapot stands on y = 0 after the transform.
    let lowest = scene
        .objects
        .iter()
        .filter_map(|o| match &o.shape {
            Shape::Triangle { vertices, .. } => Some(vertices.iter().map(|v| v.y).fold(f32::MAX, f32::min)),
            _ => None,
        })
        .fold(f32::MAX, f32::min);
    assert!(lowest.abs() < 1e-4, "lowest vertex at y = {lowest}");
}

// --- The manual ------------------------------------------------------------------

/// The `toml` code block that follows `heading` in docs/scene-format.md.
fn manual_example(heading: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/scene-format.md");
    let manual = std::fs::read_to_string(path).unwrap();
    let section = &manual[manual.find(heading).unwrap_or_else(|| panic!("no {heading:?}"))..];
    let block = &section[section.find("```toml\n").unwrap() + "```toml\n".len()..];
    block[..block.find("```").unwrap()].to_owned()
}

#[test]
fn the_manual_s_examples_parse() {
    let first = parse(&manual_example("## A first scene"));
    assert_eq!((first.objects.len(), first.lights.len()), (2, 1));

    let bunny = "usemtl fur\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    let dir = Dir::new(&[("bunny.obj", bunny)]);
    let scene = dir.scene(&manual_example("## A complete example")).unwrap();
    assert_eq!(scene.lights.len(), 1 + 16);
    let counts = scene.shape_counts();
    assert_eq!((counts.spheres, counts.cylinders, counts.cones, counts.polygons, counts.triangles), (3, 1, 1, 2, 4));
    let brass = scene.materials.iter().position(|m| m.name == "brass").unwrap() as u32;
    assert!(scene.objects.iter().filter(|o| matches!(o.shape, Shape::Triangle { .. })).all(|o| o.material == brass));
}

#[test]
fn shapes_whose_bounds_overflow_f32_are_refused_at_their_table() {
    let sphere = "[[spheres]]\ncenter = [-3.4e38, 0, 0]\nradius = 3.4e38\n";
    assert_error(
        &with_camera(sphere),
        7,
        "a sphere within 1e18 of the origin (crescendo traces in f32), found one reaching 6.8e38",
    );
    let cone = "[[cones]]\nbase = [0, 0, 0]\nbase_radius = 1e30\napex = [0, 1, 0]\napex_radius = 0\n";
    assert_error(&with_camera(cone), 7, "a cone within 1e18");
    let polygon = "[[polygons]]\nvertices = [[0, 0, 0], [2e18, 0, 0], [0, 2e18, 0]]\n";
    assert_error(&with_camera(polygon), 7, "a polygon within 1e18");
    // A mesh pushed past the range by its transform: refused at its `file`.
    let dir = Dir::new(&[("tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")]);
    let far = mesh_scene("file = \"tri.obj\"\ntransform = { scale = 1e30 }")
        .replace("[[meshes]]", "[materials.default]\n[[meshes]]");
    let e = dir.scene(&far).unwrap_err();
    assert!(e.contains("scene.toml:9:8: expected a mesh (once transformed) within 1e18 of the origin"), "{e}");
}
