//! Scenes whose images are known in closed form.
use crescendo_accel::{Aggregate, Ray};
use crescendo_scene::{Camera, Material, Object, PointLight, Scene, Shape};
use crescendo_tracer::{CameraRays, RayCounts, SampleGrid, ShadowCache, TraceOptions, Tracer, render};
use glam::{Vec3, Vec3A};

fn material(color: Vec3, kd: f32, ks: f32, transmittance: f32, ior: f32) -> Material {
    Material { color, kd, ks, shine: 10.0, transmittance, ior, ..Material::default() }
}

fn quad(corners: [[f32; 3]; 4], material: u32) -> Object {
    Object { shape: Shape::Polygon { vertices: corners.map(Vec3::from).to_vec() }, material }
}

fn looking_down_z(width: u32, height: u32, fov_deg: f32) -> Camera {
    Camera { from: Vec3::ZERO, at: Vec3::NEG_Z, up: Vec3::Y, fov_deg, width, height, ..Camera::default() }
}

fn trace(scene: &Scene, ray: Ray) -> (Vec3, RayCounts) {
    let aggregate = Aggregate::build(scene);
    let tracer = Tracer::new(scene, &aggregate, TraceOptions::default());
    let mut counts = RayCounts::default();
    (tracer.trace_eye(&ray, &mut counts, &mut ShadowCache::default()), counts)
}

#[test]
fn sphere_silhouette_and_shade_match_the_closed_form() {
    // A unit sphere 5 units ahead, lit from the eye: a pixel is covered exactly
    // when its ray is within asin(1/5) of the axis, and its shade is N.L.
    let (w, h) = (81, 81);
    let scene = Scene {
        camera: looking_down_z(w, h, 40.0),
        background: Vec3::new(0.0, 0.0, 1.0),
        lights: vec![PointLight { position: Vec3::ZERO, color: Vec3::ONE }],
        materials: vec![material(Vec3::new(1.0, 0.5, 0.25), 1.0, 0.0, 0.0, 1.0)],
        objects: vec![Object {
            shape: Shape::Sphere { center: Vec3::new(0.0, 0.0, -5.0), radius: 1.0, inside: false },
            material: 0,
        }],
        ..Scene::default()
    };
    let aggregate = Aggregate::build(&scene);
    let tracer = Tracer::new(&scene, &aggregate, TraceOptions::default());
    let (image, counts) = render(&tracer, w, h, SampleGrid::PixelCentres, &|_| {});
    let camera = CameraRays::new(&scene.camera, w, h);
    let edge = (1.0f32 / 5.0).asin();
    let mut covered = 0;
    for y in 0..h {
        for x in 0..w {
            let d = camera.direction(x as f32 + 0.5, y as f32 + 0.5);
            let angle = d.angle_between(Vec3A::NEG_Z);
            let px = image.get(x, y);
            if (angle - edge).abs() < 1e-3 {
                continue;
            }
            if angle < edge {
                covered += 1;
                // Hit point and normal in closed form; the light sits at the eye.
                let c = Vec3A::new(0.0, 0.0, -5.0);
                let b = d.dot(c);
                let t = b - (b * b - 24.0).sqrt();
                let n = (d * t - c).normalize();
                let shade = n.dot(-d);
                assert!((px - Vec3::new(1.0, 0.5, 0.25) * shade).abs().max_element() < 1e-4, "pixel {x},{y}");
            } else {
                assert_eq!(px, scene.background, "pixel {x},{y} should miss");
            }
        }
    }
    assert!(covered > 100);
    let hits = image.pixels.iter().filter(|&&p| p != scene.background).count();
    assert_eq!(counts.eye_hit, hits as u64);
    // The centre pixel looks straight at the nearest point: full N.L.
    assert!((image.get(40, 40) - Vec3::new(1.0, 0.5, 0.25)).abs().max_element() < 1e-5);
}

/// A glass slab of thickness 1 between z = -1 and z = -2, and a wall at z = -10,
/// red where x < edge and green beyond, lit from between slab and wall.
fn slab_scene(ior: f32, edge: f32) -> Scene {
    let big = 50.0;
    Scene {
        camera: looking_down_z(1, 1, 60.0),
        lights: vec![PointLight { position: Vec3::new(0.0, 0.0, -5.0), color: Vec3::ONE }],
        materials: vec![
            material(Vec3::ONE, 0.0, 0.0, 1.0, ior),
            material(Vec3::X, 1.0, 0.0, 0.0, 1.0),
            material(Vec3::Y, 1.0, 0.0, 0.0, 1.0),
        ],
        objects: vec![
            quad([[-big, -big, -1.0], [big, -big, -1.0], [big, big, -1.0], [-big, big, -1.0]], 0),
            // The far face's outward normal points away from the eye, as a solid's would.
            quad([[-big, big, -2.0], [big, big, -2.0], [big, -big, -2.0], [-big, -big, -2.0]], 0),
            quad([[-big, -big, -10.0], [edge, -big, -10.0], [edge, big, -10.0], [-big, big, -10.0]], 1),
            quad([[edge, -big, -10.0], [big, -big, -10.0], [big, big, -10.0], [edge, big, -10.0]], 2),
        ],
        ..Scene::default()
    }
}

#[test]
fn refracting_slab_shifts_the_ray_sideways_by_snells_law() {
    // At 40 degrees, a slab of ior 1.5 and thickness 1 shifts the ray by
    // tan(40) - tan(asin(sin(40) / 1.5)) ~ 0.364 towards the axis. The wall's
    // colour edge sits halfway between the straight and the refracted landing points.
    let theta = 40f32.to_radians();
    let inside = (theta.sin() / 1.5).asin();
    let straight = 10.0 * theta.tan();
    let refracted = straight - (theta.tan() - inside.tan());
    let edge = 0.5 * (straight + refracted);
    let ray = Ray::new_inf(Vec3A::ZERO, Vec3A::new(theta.sin(), 0.0, -theta.cos()));

    let (glass, _) = trace(&slab_scene(1.5, edge), ray);
    assert!(glass.x > 0.0 && glass.y == 0.0, "refracted ray should land on red, got {glass}");

    let (air, _) = trace(&slab_scene(1.0, edge), ray);
    assert!(air.y > 0.0 && air.x == 0.0, "with ior 1 the ray goes straight to green, got {air}");

    // Moving the edge just past the predicted landing point flips the colour.
    let (past, _) = trace(&slab_scene(1.5, refracted - 0.01), ray);
    assert!(past.y > 0.0 && past.x == 0.0, "got {past}");
}

#[test]
fn total_internal_reflection_spawns_only_a_reflection() {
    // The eye is inside glass (ior 1.5): the interface's front faces away from it.
    // Past the critical angle asin(1/1.5) = 41.8 degrees no ray is transmitted.
    let scene = Scene {
        camera: looking_down_z(1, 1, 60.0),
        materials: vec![material(Vec3::ONE, 0.0, 0.1, 0.9, 1.5)],
        objects: vec![quad([[-50.0, 50.0, -1.0], [50.0, 50.0, -1.0], [50.0, -50.0, -1.0], [-50.0, -50.0, -1.0]], 0)],
        ..Scene::default()
    };
    let at = |deg: f32| Ray::new_inf(Vec3A::ZERO, Vec3A::new(deg.to_radians().sin(), 0.0, -deg.to_radians().cos()));
    let (_, steep) = trace(&scene, at(30.0));
    assert_eq!((steep.reflected, steep.transmitted), (1, 1), "{steep:?}");
    let (_, grazing) = trace(&scene, at(50.0));
    assert_eq!((grazing.reflected, grazing.transmitted), (1, 0), "{grazing:?}");
}

#[test]
fn shadow_of_a_sphere_has_the_predicted_radius() {
    // Light 10 above a floor, unit sphere halfway: the shadow is a disc of radius
    // 10 tan(asin(1/5)) = 2.0412 around the foot of the light.
    let scene = Scene {
        ambient: Vec3::splat(0.1),
        lights: vec![PointLight { position: Vec3::new(0.0, 10.0, 0.0), color: Vec3::ONE }],
        materials: vec![material(Vec3::ONE, 1.0, 0.0, 0.0, 1.0)],
        objects: vec![
            quad([[-50.0, 0.0, 50.0], [50.0, 0.0, 50.0], [50.0, 0.0, -50.0], [-50.0, 0.0, -50.0]], 0),
            Object {
                shape: Shape::Sphere { center: Vec3::new(0.0, 5.0, 0.0), radius: 1.0, inside: false },
                material: 0,
            },
        ],
        ..Scene::default()
    };
    let radius = 10.0 * (1.0f32 / 5.0).asin().tan();
    for k in 0..8 {
        let a = k as f32 * std::f32::consts::TAU / 8.0;
        let (s, c) = a.sin_cos();
        for (r, lit) in [(radius - 0.02, false), (radius + 0.02, true)] {
            let target = Vec3A::new(r * c, 0.0, r * s);
            let eye = Vec3A::new(30.0 * c, 1.0, 30.0 * s);
            let (color, _) = trace(&scene, Ray::new_inf(eye, (target - eye).normalize()));
            let ambient_only = 0.1;
            if lit {
                assert!(color.x > ambient_only + 0.5, "r {r} azimuth {k}: {color}");
            } else {
                assert!((color.x - ambient_only).abs() < 1e-6, "r {r} azimuth {k}: {color}");
            }
        }
    }
}

#[test]
fn weightless_rays_are_cast_only_when_asked() {
    // A transmitter with Ks = 0 reflects with weight 0: SPD counts that ray,
    // the image cannot see it.
    let scene = slab_scene(1.5, 0.0);
    let aggregate = Aggregate::build(&scene);
    let ray = Ray::new_inf(Vec3A::ZERO, Vec3A::new(0.3, 0.0, -1.0).normalize());
    let run = |weightless_rays| {
        let options = TraceOptions { weightless_rays, ..TraceOptions::default() };
        let mut counts = RayCounts::default();
        let color = Tracer::new(&scene, &aggregate, options).trace_eye(&ray, &mut counts, &mut ShadowCache::default());
        (color, counts)
    };
    let (lean, lean_counts) = run(false);
    let (spd, spd_counts) = run(true);
    assert_eq!(lean, spd);
    assert_eq!(lean_counts.reflected, 0);
    assert!(spd_counts.reflected > 0);
    assert!(lean_counts.transmitted > 0 && spd_counts.transmitted >= lean_counts.transmitted);
}

#[test]
fn one_sided_surfaces_are_invisible_from_behind() {
    let mut scene = Scene {
        background: Vec3::splat(0.5),
        ambient: Vec3::ONE,
        materials: vec![material(Vec3::X, 1.0, 0.0, 0.0, 1.0)],
        // Front face (counter-clockwise) looks away from the eye, down -z.
        objects: vec![quad([[-1.0, 1.0, -1.0], [1.0, 1.0, -1.0], [1.0, -1.0, -1.0], [-1.0, -1.0, -1.0]], 0)],
        ..Scene::default()
    };
    let ray = Ray::new_inf(Vec3A::ZERO, Vec3A::NEG_Z);
    assert_eq!(trace(&scene, ray).0, Vec3::splat(0.5));
    scene.make_two_sided();
    assert_eq!(trace(&scene, ray).0, Vec3::X);
}
