//! The farm launchers in `deploy/`: the Slurm job array under a real single-node
//! Slurm, and the Kubernetes Indexed Job's manifest, read for what it relies on.
mod common;

use common::{BIN, has_parts, on_path};
use std::path::{Path, PathBuf};
use std::process::Command;

fn deploy(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy").join(path)
}

#[test]
fn a_slurm_job_array_with_a_task_killed_and_requeued_merges_into_the_one_machine_frame() {
    let mut missing: Vec<String> =
        ["munged", "slurmctld", "slurmd", "sbatch"].into_iter().filter(|p| !on_path(p)).map(String::from).collect();
    // The script starts a single-node Slurm of its own, which takes root.
    if unsafe { libc::geteuid() } != 0 {
        missing.push("root".into());
    }
    let test = "a_slurm_job_array_with_a_task_killed_and_requeued_merges_into_the_one_machine_frame";
    if !has_parts(test, &missing, "apt-get install slurm-wlm munge, and run as root") {
        return;
    }
    let o = Command::new("bash").arg(deploy("slurm/test-local.sh")).arg(BIN).output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.contains("merged frame identical") && out.contains("resuming: "), "{out}");
    assert!(out.contains("12 tiles on 2 slots (never more running)"), "{out}");
}

#[test]
fn the_kubernetes_manifest_is_an_indexed_job_each_pod_rendering_its_task_from_the_shared_plan() {
    let text = std::fs::read_to_string(deploy("kubernetes/crescendo-tiles.yaml")).unwrap();
    let docs = yaml_rust2::YamlLoader::load_from_str(&text).unwrap();
    assert_eq!(docs.len(), 1);
    let job = &docs[0];
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    assert_eq!(job["kind"].as_str(), Some("Job"));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"), "JOB_COMPLETION_INDEX is set only in Indexed mode");
    let completions = spec["completions"].as_i64().unwrap();
    // More tiles than pods at once: the Job hands out the rest as pods finish.
    let parallelism = spec["parallelism"].as_i64().unwrap();
    assert!(parallelism >= 1 && parallelism < completions, "parallelism {parallelism}, completions {completions}");
    assert!(spec["backoffLimitPerIndex"].as_i64().unwrap() >= 1, "a failed pod must run again");
    let pod = &spec["template"]["spec"];
    assert_eq!(pod["restartPolicy"].as_str(), Some("Never"), "backoffLimitPerIndex needs restartPolicy Never");
    assert!(pod["terminationGracePeriodSeconds"].as_i64().unwrap() >= 30, "time to save a checkpoint on SIGTERM");
    let containers = pod["containers"].as_vec().unwrap();
    assert_eq!(containers.len(), 1);
    let c = &containers[0];
    let line: Vec<&str> =
        c["command"].as_vec().unwrap().iter().chain(c["args"].as_vec().unwrap()).filter_map(|v| v.as_str()).collect();
    let line = line.join(" ");
    assert!(line.contains("exec crescendo render --plan "), "{line}");
    assert!(line.contains("--tile \"$JOB_COMPLETION_INDEX\""), "{line}");
    // The plan folder the command names lies on the volume the pod mounts, a claim every pod shares.
    let plan = line.split("--plan ").nth(1).unwrap().split_whitespace().next().unwrap();
    let mounts = c["volumeMounts"].as_vec().unwrap();
    let mount =
        mounts.iter().find(|m| plan.starts_with(m["mountPath"].as_str().unwrap())).expect("the plan is mounted");
    let volume = pod["volumes"].as_vec().unwrap().iter().find(|v| v["name"] == mount["name"]).expect("its volume");
    assert!(volume["persistentVolumeClaim"]["claimName"].as_str().is_some());
    // The command line parses as crescendo's (with a task index in place of the
    // variable): it gets as far as looking for the plan, which is not here.
    let args: Vec<String> = line
        .split_once("exec crescendo ")
        .unwrap()
        .1
        .replace("\"$JOB_COMPLETION_INDEX\"", "0")
        .split_whitespace()
        .map(String::from)
        .collect();
    let o = Command::new(BIN).args(&args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(1) && err.contains("/farm/plan/plan.json: cannot read"), "{err}");
}
