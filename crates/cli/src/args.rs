//! Every flag, defined once; clap derives parsing and `--help` from these.
use clap::parser::ValueSource;
use clap::{ArgMatches, Args, CommandFactory, FromArgMatches, Parser, Subcommand, ValueEnum};
use crescendo_tracer::MAX_DEPTH;
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(name = "crescendo", version, about = "A Whitted ray tracer whose images grow in realism")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

impl Cli {
    /// The command line, parsed and checked; on an error, clap's message and exit
    /// status 2, as for any other misuse.
    pub fn parse_checked() -> Cli {
        let mut command = Cli::command();
        let matches = command.clone().get_matches();
        if let Some(message) = resume_conflict(&command, &matches) {
            command.build();
            let render = command.find_subcommand_mut("render").expect("render is a subcommand");
            render.error(clap::error::ErrorKind::ArgumentConflict, message).exit();
        }
        Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
    }

    pub fn threads(&self) -> Option<usize> {
        match &self.command {
            Command::Render(a) => a.image.threads,
            Command::Stats(a) => a.threads,
            Command::BenchRays(a) => a.threads,
            Command::View(a) => a.image.threads,
            Command::Plan(a) => a.threads,
            Command::Surfaces(a) => a.threads,
            Command::Info(_) | Command::Diff(_) | Command::Checkpoint(_) | Command::Convert(_) | Command::Merge(_) => {
                None
            }
        }
    }
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render the complete image (every pixel, the full shading tree).
    Render(RenderArgs),
    /// Describe a scene: primitives, lights, materials, camera, bounds, BVH.
    Info(InfoArgs),
    /// Count SPD's rays: 513 x 513 eye rays at the pixel corners, full tree.
    Stats(StatsArgs),
    /// Measure primary, shadow and secondary ray throughput on a mesh or scene.
    BenchRays(BenchRaysArgs),
    /// Compare two images: RMSE, PSNR, mean FLIP; optionally write the difference.
    Diff(DiffArgs),
    /// Tell what a --checkpoint file holds, and whether it can be resumed.
    Checkpoint(CheckpointArgs),
    /// Write a scene (NFF or native) in the native TOML format.
    Convert(ConvertArgs),
    /// Watch the image grow in the browser and steer it: a local server and its page.
    View(ViewArgs),
    /// Cut a frame (or an animation's frames) into tiles of even cost for a render
    /// farm: one task a frame's tile, each run by `render --plan DIR --tile I`.
    Plan(PlanArgs),
    /// Put a farm's frame together from the tiles that have landed.
    Merge(MergeArgs),
    /// Draw the surfaces that `reconstruct=edges` tells apart, each pixel the one
    /// its centre's eye ray meets: a colour a surface, black the background.
    Surfaces(SurfacesArgs),
}

/// Which scene, and how to read it.
#[derive(Args, Debug, Clone)]
pub struct SceneArgs {
    /// An NFF file (.nff), a native scene (.toml), either optionally gzipped.
    /// Without one, the scene built into the binary.
    pub scene: Option<PathBuf>,
    /// Make every surface two-sided (SPD's rule for the teapot).
    #[arg(long)]
    pub two_sided: bool,
}

/// How large an image, on how many threads: `render` and `view` alike.
#[derive(Args, Debug, Clone)]
pub struct ImageArgs {
    /// Image size, overriding the scene's.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    /// The most memory the image and its session may take (`512MiB`, `8GiB`);
    /// a render that would need more is refused before it starts, saying what
    /// size would fit. Default: three quarters of the machine's memory.
    #[arg(long, value_name = "SIZE", value_parser = crescendo_session::parse_bytes)]
    pub max_memory: Option<u64>,
}

#[derive(Args, Debug, Clone)]
pub struct TraceArgs {
    /// Deepest shading-tree level; the eye ray is level 1.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=MAX_DEPTH as i64))]
    pub depth: u32,
    /// Do not spawn rays whose accumulated weight is below this (0: spawn all, SPD's rule).
    #[arg(long, default_value_t = 0.0, value_parser = parse_finite)]
    pub min_weight: f32,
    /// Also cast rays of weight 0 (reflections off transmitters with Ks = 0), which
    /// cannot change the image but which SPD's ray counts include. `stats` always does.
    #[arg(long)]
    pub spd_rays: bool,
}

impl TraceArgs {
    pub fn options(&self) -> crescendo_tracer::TraceOptions {
        crescendo_tracer::TraceOptions {
            max_depth: self.depth,
            min_weight: self.min_weight,
            weightless_rays: self.spd_rays,
        }
    }
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[command(flatten)]
    pub trace: TraceArgs,
    /// Output image: .png (8-bit) or .exr (linear float).
    #[arg(short, long, default_value = "crescendo.png")]
    pub output: PathBuf,
    #[command(flatten)]
    pub image: ImageArgs,
    /// PNG transfer curve (default: what the scene asks for; NFF: linear).
    #[arg(long, value_enum)]
    pub encoding: Option<EncodingArg>,
    /// EXR sample precision.
    #[arg(long, value_enum, default_value_t = ExrArg::Half)]
    pub exr: ExrArg,
    /// Shoot rays at pixel corners and average them (SPD's procedure) instead of centres.
    #[arg(long, conflicts_with = "steps")]
    pub corners: bool,
    /// Also show the image in tev, listening at HOST:PORT (tev's default: 127.0.0.1:14158):
    /// when done, or with --steps after each step.
    #[arg(long, value_name = "HOST:PORT")]
    pub display_server: Option<String>,
    /// Run a progressive session through `;`-separated steps, e.g.
    /// "depth=1; depth=2; depth=3" (parameters: depth, reuse; and for width
    /// refinement cell, min-cell, tolerance, inclusion, reconstruct, region, e.g.
    /// "cell=16 tolerance=0.05 depth=1; min-cell=1/2 depth=5"; `auto` refines by
    /// priority, e.g. "auto,budget=100k; auto"). Writes step-NN.png and
    /// stats.json into --out-dir.
    #[arg(long, value_name = "STEPS")]
    pub steps: Option<String>,
    /// With --steps, also write step-NN-points.png: the traced sample points, white
    /// over the dimmed image.
    #[arg(long, requires = "steps")]
    pub points: bool,
    /// Where a progressive session writes its images and stats.json.
    #[arg(long, value_name = "DIR", default_value = "crescendo-steps", requires = "steps")]
    pub out_dir: PathBuf,
    /// Also render the conventional final image (at the last step's depth) and
    /// add each step's PSNR and FLIP against it.
    #[arg(long, value_enum, requires = "steps")]
    pub reference: Option<ReferenceArg>,
    /// With --steps: how the eye rays of a cell the inclusion test split find their
    /// first hit: among the cell's candidate objects (the paper's hierarchical
    /// ordering), or in the whole BVH.
    #[arg(long, value_enum, default_value = "candidates", requires = "steps")]
    pub eye_rays: EyeRaysArg,
    /// Save the session to FILE every --checkpoint-every seconds, on Ctrl-C
    /// (SIGINT, SIGTERM: then exit) and at the end, so that --resume can go on
    /// from there. Atomic: the file is always the last checkpoint whole.
    #[arg(long, value_name = "FILE", conflicts_with = "corners")]
    pub checkpoint: Option<PathBuf>,
    /// With --checkpoint: keep it when the render completes, a last one of the
    /// whole session (to go on later with more steps); without, a completed
    /// render removes its checkpoint, its images being the result.
    #[arg(long, requires = "checkpoint")]
    pub keep_checkpoint: bool,
    /// Seconds between two checkpoints (with --checkpoint or --plan; default 30).
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds)]
    pub checkpoint_every: Option<f64>,
    /// Go on with the render a --checkpoint FILE saved, with the flags it was
    /// started with (only --threads may be given anew): no point traced again,
    /// the same images as a render never stopped.
    #[arg(long, value_name = "FILE")]
    pub resume: Option<PathBuf>,
    /// Render one task of the tile plan in DIR (`crescendo plan`) as a session of
    /// its own: the image goes to DIR/tiles/NNNN.exr after every step, its
    /// stats.json and checkpoint beside it. Run again, the task resumes from its
    /// checkpoint. SCENE defaults to the plan's.
    #[arg(long, value_name = "DIR", requires = "tile", conflicts_with_all = PLAN_FIXES)]
    pub plan: Option<PathBuf>,
    /// With --plan: which task (from 0; frame by frame, tile by tile).
    #[arg(long, value_name = "I", requires = "plan")]
    pub tile: Option<usize>,
}

impl RenderArgs {
    pub fn checkpoint_every(&self) -> f64 {
        self.checkpoint_every.unwrap_or(30.0)
    }
}

/// The flags of `render` that a tile plan decides.
const PLAN_FIXES: [&str; 6] = ["size", "output", "corners", "points", "out_dir", "checkpoint"];

/// The only arguments `render --resume` takes: every other one, the resumed render
/// takes from its checkpoint, so a flag added later is refused with it too.
const RESUME_TAKES: [&str; 2] = ["resume", "threads"];

/// Why a `render --resume` command line is refused: it names an argument the
/// checkpoint decides.
fn resume_conflict(command: &clap::Command, matches: &ArgMatches) -> Option<String> {
    let ("render", render) = matches.subcommand()? else { return None };
    render.get_one::<PathBuf>("resume")?;
    let args = command.find_subcommand("render")?.get_arguments();
    let given: Vec<String> = args
        .filter(|a| {
            let id = a.get_id().as_str();
            !RESUME_TAKES.contains(&id) && render.value_source(id) == Some(ValueSource::CommandLine)
        })
        .map(|a| match a.get_long() {
            Some(long) => format!("'--{long}'"),
            None => format!("'{}'", a.get_id().as_str().to_uppercase()),
        })
        .collect();
    (!given.is_empty()).then(|| {
        format!(
            "the argument '--resume <FILE>' cannot be used with {}: a resumed render takes them from its \
             checkpoint (only --threads may be given anew)",
            given.join(", ")
        )
    })
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum EyeRaysArg {
    Candidates,
    Bvh,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceArg {
    Full,
}

#[derive(Args, Debug)]
pub struct DiffArgs {
    /// The reference image (PNG).
    pub a: PathBuf,
    /// The image compared with it (PNG of the same size).
    pub b: PathBuf,
    /// Write the scaled absolute difference here (PNG).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Multiply the difference by this before writing it.
    #[arg(long, default_value_t = 4.0, value_parser = parse_finite)]
    pub scale: f32,
    /// Write A, B and the scaled difference side by side here (PNG).
    #[arg(long, value_name = "PNG")]
    pub montage: Option<PathBuf>,
    /// Count the pixels that differ by more than this (of 255) in some channel.
    #[arg(long, default_value_t = 8)]
    pub off: u8,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ConvertArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// The native scene to write (.toml).
    #[arg(short, long)]
    pub output: PathBuf,
}

#[derive(Args, Debug)]
pub struct CheckpointArgs {
    /// A file `render --checkpoint` wrote.
    pub file: PathBuf,
}

#[derive(Args, Debug)]
pub struct SurfacesArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Image size (default: the scene's).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    /// Tell apart also what each hit sends on meets: the lights that light it
    /// (`--bounce=shadows`), the surfaces its reflected and transmitted rays meet
    /// (`--bounce=mirrors`), or both (`--bounce`).
    #[arg(long, value_name = "WHAT", num_args = 0..=1, require_equals = true, default_missing_value = "all")]
    pub bounce: Option<BounceArg>,
    /// The image to write (PNG). Its colours are the surfaces' numbers, scrambled
    /// but one to one: pixels of one colour are one surface.
    #[arg(short, long, default_value = "surfaces.png")]
    pub output: PathBuf,
}

/// What `surfaces --bounce` tells apart besides the surfaces.
#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum BounceArg {
    All,
    Shadows,
    Mirrors,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
}

#[derive(Args, Debug)]
pub struct StatsArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[command(flatten)]
    pub trace: TraceArgs,
    /// Image size whose pixel corners are traced (default: the scene's).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchRaysArgs {
    /// A Wavefront OBJ mesh (.obj, .obj.gz; only `v` and `f` lines are read) or any
    /// scene file crescendo loads (its camera and first light are then the defaults).
    pub scene: PathBuf,
    /// Camera position (default: bounds centre + (0, 0, 2.5 x bounding radius), or the
    /// scene camera's).
    #[arg(long, value_parser = parse_vec3)]
    pub eye: Option<[f32; 3]>,
    /// Look-at point (default: bounds centre, or the scene camera's).
    #[arg(long, value_parser = parse_vec3)]
    pub at: Option<[f32; 3]>,
    /// Up vector (default: 0,1,0, or the scene camera's).
    #[arg(long, value_parser = parse_vec3)]
    pub up: Option<[f32; 3]>,
    /// Vertical field of view in degrees, between the outer edges of the image
    /// (default: 45, or the scene camera's angle).
    #[arg(long, value_parser = parse_fov)]
    pub fov: Option<f32>,
    #[arg(long, value_name = "WxH", value_parser = parse_size, default_value = "1024x1024")]
    pub size: (u32, u32),
    /// Point light for the shadow rays (default: bounds centre + (0, 2 x radius, 0), or
    /// the scene's first light).
    #[arg(long, value_parser = parse_vec3)]
    pub light: Option<[f32; 3]>,
    /// Threads for the multi-threaded figures (default: all cores).
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
    /// Repetitions per measurement; the median is reported.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..))]
    pub reps: u32,
    /// Seed for the secondary-ray directions.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ViewArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Port to listen on (0: a free one, which the printed URL names).
    #[arg(long, default_value_t = 7878)]
    pub port: u16,
    /// Address to listen on. Anything but loopback lets other machines reach the
    /// viewer (with the token).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: std::net::IpAddr,
    /// Also accept requests naming NAME as their host (`Host: NAME` or
    /// `NAME:PORT`), as a proxy in front of the viewer does; repeatable. Besides
    /// NAME, a viewer takes the address it listens on and, on a wildcard
    /// (`0.0.0.0`, `::`), the machine's names and addresses.
    #[arg(long, value_name = "NAME")]
    pub allow_host: Vec<String>,
    #[command(flatten)]
    pub image: ImageArgs,
    /// Transfer curve of the shown image (default: what the scene asks for; NFF: linear).
    #[arg(long, value_enum)]
    pub encoding: Option<EncodingArg>,
    /// Also stream the image to tev, listening at HOST:PORT, as it refines.
    #[arg(long, value_name = "HOST:PORT")]
    pub display_server: Option<String>,
    /// Show a farm's frame as its tiles land, from the tile plan in DIR
    /// (`crescendo plan`), instead of rendering a scene.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["scene", "size", "display_server", "encoding"])]
    pub farm: Option<PathBuf>,
    /// With --farm: which frame (from 0).
    #[arg(long, default_value_t = 0, requires = "farm")]
    pub frame: usize,
}

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// The scene file (NFF or native); several make an animation, a frame each, in order.
    #[arg(required = true, value_name = "SCENE")]
    pub scenes: Vec<PathBuf>,
    /// Make every surface two-sided (SPD's rule for the teapot).
    #[arg(long)]
    pub two_sided: bool,
    /// Tiles a frame is cut into. Default: a multiple of --slots, as many tiles
    /// a slot as keep the tasks' starts (reading the scene, building its BVH,
    /// writing the tile: about 0.03 s each) within 1% of the frame's estimated
    /// work.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub tiles: Option<u32>,
    /// The tasks the farm runs at once (Slurm's `--array=0-N%P`, Kubernetes'
    /// `parallelism`), which the default tile count is a multiple of: tiles of
    /// interleaved rows cost alike, so the slots finish together.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub slots: u32,
    /// Cut rectangles of even estimated cost instead of interleaved rows: what
    /// tasks with --steps need, since a session refines the cells of a rectangle.
    #[arg(long)]
    pub rects: bool,
    /// Frame size, overriding the first scene's.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// With --rects, tile origins lie at multiples of this many pixels (a power
    /// of two); the tasks' steps may use cells of up to this side.
    #[arg(long, default_value_t = 64, value_parser = parse_align)]
    pub align: u32,
    /// Depth of the coarse trace that measures what each part of the frame costs.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=MAX_DEPTH as i64))]
    pub depth: u32,
    /// PNG transfer curve of the merged frame (default: what the scene asks for).
    #[arg(long, value_enum)]
    pub encoding: Option<EncodingArg>,
    /// The plan's folder: plan.json, and the tasks' files in tiles/.
    #[arg(long, value_name = "DIR")]
    pub out_dir: PathBuf,
    /// Worker threads of the coarse trace (default: all cores).
    #[arg(long, value_parser = parse_threads)]
    pub threads: Option<usize>,
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// A folder `crescendo plan` made.
    pub plan: PathBuf,
    /// The frame: .png or .exr. For a plan of several frames, a run of `#` is
    /// replaced by the frame number (`frame-####.png`).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Merge this frame only (from 0).
    #[arg(long)]
    pub frame: Option<usize>,
    /// Keep merging as tiles land, until every tile is done.
    #[arg(long)]
    pub watch: bool,
    /// EXR sample precision.
    #[arg(long, value_enum, default_value_t = ExrArg::Half)]
    pub exr: ExrArg,
}

#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum EncodingArg {
    Linear,
    Srgb,
}

impl EncodingArg {
    /// The encoding asked for, or the scene's own.
    pub fn or_scene(arg: Option<EncodingArg>, scene: crescendo_film::Encoding) -> crescendo_film::Encoding {
        match arg {
            Some(EncodingArg::Linear) => crescendo_film::Encoding::Linear,
            Some(EncodingArg::Srgb) => crescendo_film::Encoding::Srgb,
            None => scene,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum ExrArg {
    Half,
    Float,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("expected WxH, found `{s}`"))?;
    let dim = |v: &str| match v.trim().parse::<u32>() {
        Ok(n) if (1..=65536).contains(&n) => Ok(n),
        _ => Err(format!("expected a size from 1 to 65536, found `{v}`")),
    };
    Ok((dim(w)?, dim(h)?))
}

fn parse_align(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(n) if n.is_power_of_two() && n <= 4096 => Ok(n),
        _ => Err(format!("expected a power of two of pixels from 1 to 4096, found `{s}`")),
    }
}

/// The most worker threads a command starts: more only cost memory (each has
/// its stack and buffers) and time to start; a million took 20 s and 245 MB.
pub const MAX_THREADS: usize = 1024;

fn parse_threads(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=MAX_THREADS).contains(&n) => Ok(n),
        _ => Err(format!("expected a number of threads from 1 to {MAX_THREADS}, found `{s}`")),
    }
}

/// A finite number: `nan` and `inf` parse as `f32` but mean nothing as a flag
/// (`--min-weight nan` silently suppressed every secondary ray).
fn parse_finite(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("expected a finite number, found `{s}`")),
    }
}

/// A field of view as the camera takes it: strictly between 0 and 180 degrees.
fn parse_fov(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(x) if x > 0.0 && x < 180.0 => Ok(x),
        _ => Err(format!("expected degrees between 0 and 180, found `{s}`")),
    }
}

fn parse_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v.is_finite() => Ok(v),
        _ => Err(format!("expected a number of seconds above 0, found `{s}`")),
    }
}

fn parse_vec3(s: &str) -> Result<[f32; 3], String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|c| c.trim().parse::<f32>().ok().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("expected x,y,z, found `{s}`"))?;
    <[f32; 3]>::try_from(v).map_err(|_| format!("expected three numbers x,y,z, found `{s}`"))
}

#[cfg(test)]
mod resume_tests {
    use super::*;

    fn refused(argv: &[&str]) -> Option<String> {
        let command = Cli::command();
        let matches = command.clone().try_get_matches_from(argv).expect("a command line clap takes");
        resume_conflict(&command, &matches)
    }

    #[test]
    fn a_resumed_render_takes_threads_and_nothing_else() {
        assert_eq!(refused(&["crescendo", "render", "--resume", "c.ckpt"]), None);
        assert_eq!(refused(&["crescendo", "render", "--resume", "c.ckpt", "--threads", "3"]), None);
        assert_eq!(refused(&["crescendo", "render", "scene.nff", "--depth", "2"]), None, "no --resume");
        for extra in [
            &["--depth", "2"][..],
            &["--two-sided"],
            &["--checkpoint-every", "5"],
            &["--exr", "half"],
            &["--plan", "p", "--tile", "1"],
            &["--steps", "depth=1"],
            &["scene.nff"],
        ] {
            let argv = [&["crescendo", "render", "--resume", "c.ckpt"][..], extra].concat();
            let message = refused(&argv).unwrap_or_else(|| panic!("{argv:?} taken"));
            assert!(message.contains("cannot be used with"), "{message}");
        }
        // Every flag of `render` but those two is refused, the ones added later too:
        // each given with a value clap takes (one of its choices, or a number).
        let mut command = Cli::command();
        command.build();
        let render = command.find_subcommand("render").unwrap();
        let (mut tried, mut flags) = (0, 0);
        for arg in render.get_arguments() {
            let Some(long) = arg.get_long().filter(|l| !["resume", "threads", "help"].contains(l)) else { continue };
            flags += 1;
            let flag = format!("--{long}");
            let takes_value = arg.get_num_args().is_some_and(|n| n.takes_values());
            let choice = arg.get_possible_values().first().map(|v| v.get_name().to_string());
            let candidates: Vec<Vec<String>> = match (takes_value, choice) {
                (false, _) => vec![vec![]],
                (true, Some(c)) => vec![vec![c]],
                (true, None) => ["1", "64x48", "1MiB", "127.0.0.1:1", "depth=1"].map(|v| vec![v.to_string()]).to_vec(),
            };
            for values in candidates {
                let mut argv = vec!["crescendo", "render", "--resume", "c.ckpt", flag.as_str()];
                argv.extend(values.iter().map(String::as_str));
                // What the flag requires: `--plan` and `--tile` each other,
                // `--keep-checkpoint` a `--checkpoint`, the session's flags
                // `--steps` (which `--corners` cannot go with).
                argv.extend(match long {
                    "plan" => &["--tile", "1"][..],
                    "tile" => &["--plan", "p"],
                    "keep-checkpoint" => &["--checkpoint", "d.ckpt"],
                    "steps" | "corners" => &[],
                    _ => &["--steps", "depth=1"],
                });
                let Ok(matches) = command.clone().try_get_matches_from(&argv) else { continue };
                let message = resume_conflict(&command, &matches).unwrap_or_else(|| panic!("{argv:?} taken"));
                assert!(message.contains(&format!("'{flag}'")), "{argv:?}: {message}");
                tried += 1;
                break;
            }
        }
        assert_eq!(tried, flags, "a flag was given no value clap takes");
    }
}
