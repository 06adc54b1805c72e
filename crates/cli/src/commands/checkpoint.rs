//! `crescendo checkpoint FILE`: what a checkpoint holds, and whether this
//! crescendo can take it up.
use crate::args::CheckpointArgs;
use crate::checkpoints;

pub fn run(args: CheckpointArgs) -> Result<(), String> {
    if crate::journal::is_journal(&args.file) {
        let j = crate::journal::open(&args.file)?;
        checkpoints::render_args(&args.file, &j.header.args, &j.header.dir)?;
        let command: Vec<String> = j.header.args.iter().map(|a| a.to_string_lossy().into_owned()).collect();
        let (w, h) = j.header.size;
        println!("{}: a plain render's journal, of crescendo {}", args.file.display(), j.header.version);
        println!("command: {} (in {})", command.join(" "), j.header.dir.display());
        println!("image: {w}x{h}, rows done: {} of {h}", j.rows_done());
        return Ok(());
    }
    let resumed = checkpoints::read(&args.file)?;
    let c = &resumed.checkpoint;
    let (w, h) = c.size();
    let command: Vec<String> = c.caller.args.iter().map(|a| a.to_string_lossy().into_owned()).collect();
    println!("{}: a checkpoint of crescendo {}", args.file.display(), crescendo_session::CHECKPOINT_VERSION);
    println!("command: {} (in {})", command.join(" "), c.caller.dir.display());
    println!("image: {w}x{h}, {} points traced", c.points_traced());
    println!("steps done: {}{}", c.steps(), if c.in_step() { ", one under way" } else { "" });
    let file = std::fs::metadata(&args.file).map_or(0, |m| m.len());
    println!("state: {} bytes, in a journal of {file} bytes", c.committed().payload);
    Ok(())
}
