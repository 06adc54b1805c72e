use crate::args::InfoArgs;
use crate::load::load_scene;
use crate::report::seconds;
use crescendo_accel::Aggregate;

pub fn run(args: InfoArgs) -> Result<(), String> {
    let loaded = load_scene(&args.scene)?;
    let s = &loaded.scene;
    let k = s.shape_counts();
    let c = &s.camera;
    println!("scene       {}", loaded.name);
    println!("parse       {}", seconds(loaded.parse_time));
    println!(
        "primitives  {} (spheres {}, cylinders {}, cones {}, polygons {}, patches {}, triangles {})",
        k.total(),
        k.spheres,
        k.cylinders,
        k.cones,
        k.polygons,
        k.patches,
        k.triangles
    );
    if s.skipped > 0 {
        println!("skipped     {} degenerate", s.skipped);
    }
    println!("lights      {}", s.lights.len());
    println!("materials   {}", s.materials.len());
    for m in &s.materials {
        println!(
            "  {:<12} color {:.3} {:.3} {:.3}  kd {} ks {} shine {} T {} ior {}{}",
            m.name,
            m.color.x,
            m.color.y,
            m.color.z,
            m.kd,
            m.ks,
            m.shine,
            m.transmittance,
            m.ior,
            if m.two_sided { "  two-sided" } else { "" }
        );
    }
    println!(
        "camera      from {} at {} up {} fov {} hither {} size {}x{}",
        c.from, c.at, c.up, c.fov_deg, c.hither, c.width, c.height
    );
    let aggregate = Aggregate::build(s);
    let i = aggregate.info();
    println!("bounds      {} .. {}", i.bounds_min, i.bounds_max);
    println!(
        "bvh         {} leaves (triangles {}, spheres {}, cones {}), {} nodes, {:.1} KiB, built in {}",
        i.triangles + i.spheres + i.cones,
        i.triangles,
        i.spheres,
        i.cones,
        i.nodes,
        i.bytes as f64 / 1024.0,
        seconds(i.build_time)
    );
    Ok(())
}
