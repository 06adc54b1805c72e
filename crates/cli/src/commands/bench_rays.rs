use crate::args::BenchRaysArgs;

pub fn run(_args: BenchRaysArgs) -> Result<(), String> {
    Err("bench-rays is not written yet".into())
}
