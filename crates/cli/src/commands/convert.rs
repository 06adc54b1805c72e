//! `crescendo convert SCENE -o OUT.toml`: a scene in the native format, which
//! reads back to the same scene.
use crate::args::ConvertArgs;
use crate::load::load_scene;
use crescendo_film::write_atomically;

pub fn run(args: ConvertArgs) -> Result<(), String> {
    let loaded = load_scene(&args.scene)?;
    let text =
        crescendo_scene::to_native(&loaded.scene).map_err(|e| format!("{}: cannot convert: {e}", loaded.name))?;
    let text = format!("# {} in crescendo's native format (docs/scene-format.md).\n\n{text}", loaded.name);
    write_atomically(&args.output, |tmp| std::fs::write(tmp, &text))
        .map_err(|e| format!("{}: cannot write: {e}", args.output.display()))?;
    eprintln!(
        "{}: {} objects, {} lights, {} materials -> {}",
        loaded.name,
        loaded.scene.objects.len(),
        loaded.scene.lights.len(),
        loaded.scene.materials.len(),
        args.output.display()
    );
    Ok(())
}
