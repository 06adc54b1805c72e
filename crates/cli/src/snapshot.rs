//! Work done on the process's state as it is at one instant, while the process
//! goes on: a periodic checkpoint written without stopping the render for more
//! than the moment it takes to copy the process's page tables.
//!
//! On Unix the work runs in a child made by `fork(2)`, whose memory is the
//! parent's at the call, shared copy-on-write: the render goes on at once, and
//! only the pages it writes while the child works are copied. The child runs no
//! thread but the one that forked, takes no lock another thread could have held
//! at the fork (it prints nothing, not even a panic; glibc's allocator is
//! made safe to use in such a child by glibc itself), ignores the signals that
//! stop a render (they are the parent's to act on), dies with the parent, and
//! leaves by `_exit`, running no destructor of the parent's. What it says comes
//! back through a pipe. Elsewhere the work runs at once, on the caller's thread.
use std::io::Read;
#[cfg(unix)]
use std::sync::Once;
#[cfg(unix)]
use std::sync::atomic::{AtomicBool, Ordering};

/// Work under way in a snapshot of the process.
pub struct Snapshot {
    #[cfg(unix)]
    child: libc::pid_t,
    #[cfg(unix)]
    said: std::io::PipeReader,
    #[cfg(not(unix))]
    done: Outcome,
}

/// What the work says: its outcome's bytes, or its error.
pub type Outcome = Result<Vec<u8>, String>;

/// Runs `work` on a snapshot of the process's memory as it is now, and returns
/// as soon as the snapshot is taken. `work`'s outcome comes back from
/// [`Snapshot::wait`].
#[cfg(unix)]
pub fn spawn(work: impl FnOnce() -> Outcome) -> Result<Snapshot, String> {
    quiet_in_snapshots();
    let (said, mut say) = std::io::pipe().map_err(|e| format!("cannot make a pipe: {e}"))?;
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: sigset_t is plain data, filled by sigemptyset/sigaddset before use.
    let mut stop: libc::sigset_t = unsafe { std::mem::zeroed() };
    let mut before: libc::sigset_t = unsafe { std::mem::zeroed() };
    // SAFETY: the calls take pointers to the two sets above, alive throughout.
    unsafe {
        libc::sigemptyset(&mut stop);
        libc::sigaddset(&mut stop, libc::SIGINT);
        libc::sigaddset(&mut stop, libc::SIGTERM);
        // Blocked on this thread across the fork, so that the child cannot take
        // a Ctrl-C meant for the parent before it ignores it (the parent's other
        // threads still take it meanwhile).
        libc::pthread_sigmask(libc::SIG_BLOCK, &stop, &mut before);
    }
    // SAFETY: the child touches only what this thread owns or copied, as the
    // module's doc says, and leaves by `_exit`.
    let child = unsafe { libc::fork() };
    if child == 0 {
        // SAFETY: signal dispositions and prctl are async-signal-safe calls.
        unsafe {
            libc::signal(libc::SIGINT, libc::SIG_IGN);
            libc::signal(libc::SIGTERM, libc::SIG_IGN);
            #[cfg(target_os = "linux")]
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            if libc::getppid() != parent {
                libc::_exit(2);
            }
        }
        drop(said);
        IN_SNAPSHOT.store(true, Ordering::Relaxed);
        let outcome = run(work);
        use std::io::Write;
        let (mark, said) = match &outcome {
            Ok(bytes) => (b'+', &bytes[..]),
            Err(error) => (b'-', error.as_bytes()),
        };
        let _ = say.write_all(&[mark]).and_then(|()| say.write_all(said));
        // SAFETY: leaves the child at once, as it must (no atexit handler or
        // destructor of the parent's state runs twice).
        unsafe { libc::_exit(if outcome.is_ok() { 0 } else { 1 }) }
    }
    // SAFETY: puts back the mask read above.
    unsafe { libc::pthread_sigmask(libc::SIG_SETMASK, &before, std::ptr::null_mut()) };
    if child < 0 {
        return Err(format!("cannot start the checkpoint writer: {}", std::io::Error::last_os_error()));
    }
    drop(say);
    Ok(Snapshot { child, said })
}

/// Set in a snapshot's child: its panics are errors it reports, not messages.
#[cfg(unix)]
static IN_SNAPSHOT: AtomicBool = AtomicBool::new(false);

/// Wraps the panic hook, once, in the parent, so that a snapshot's child never
/// prints a panic: printing takes the standard error's lock, which another
/// thread may have held at the fork, and setting a hook in the child would take
/// the hook's lock, which a thread panicking at the fork held.
#[cfg(unix)]
fn quiet_in_snapshots() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !IN_SNAPSHOT.load(Ordering::Relaxed) {
                previous(info)
            }
        }));
    });
}

/// Runs `work` at once: without `fork(2)` there is no snapshot to take.
#[cfg(not(unix))]
pub fn spawn(work: impl FnOnce() -> Outcome) -> Result<Snapshot, String> {
    Ok(Snapshot { done: run(work) })
}

/// `work`'s outcome, a panic counted as an error.
fn run(work: impl FnOnce() -> Outcome) -> Outcome {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(work))
        .unwrap_or_else(|_| Err("the checkpoint writer failed".into()))
}

impl Snapshot {
    /// Waits for the work to end; its outcome, and the processor time it took
    /// where it ran in a child (user and system).
    #[cfg(unix)]
    pub fn wait(mut self) -> (Outcome, Option<std::time::Duration>) {
        let mut said = Vec::new();
        let read = self.said.read_to_end(&mut said);
        let mut status = 0;
        // SAFETY: rusage is plain data, filled by wait4.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: waits for our own child, writing its status and usage into the two above.
        let waited = unsafe { libc::wait4(self.child, &mut status, 0, &mut usage) };
        if waited != self.child {
            let e = format!("cannot wait for the checkpoint writer: {}", std::io::Error::last_os_error());
            return (Err(e), None);
        }
        let time = |t: libc::timeval| std::time::Duration::new(t.tv_sec as u64, t.tv_usec as u32 * 1000);
        let cpu = time(usage.ru_utime) + time(usage.ru_stime);
        let body = said.get(1..).unwrap_or_default();
        let outcome = match (read, said.first(), libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0) {
            (Ok(_), Some(b'+'), true) => Ok(body.to_vec()),
            (Ok(_), Some(b'-'), _) => Err(String::from_utf8_lossy(body).into_owned()),
            _ if libc::WIFSIGNALED(status) => Err(format!(
                "the checkpoint writer (process {}) was killed by signal {}",
                self.child,
                libc::WTERMSIG(status)
            )),
            _ => Err(format!("the checkpoint writer (process {}) failed", self.child)),
        };
        (outcome, Some(cpu))
    }

    /// The work's outcome (its time was the caller's).
    #[cfg(not(unix))]
    pub fn wait(self) -> (Outcome, Option<std::time::Duration>) {
        (self.done, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_work_sees_memory_as_it_was_when_the_snapshot_was_taken() {
        let mut state = vec![1u8; 1 << 20];
        let seen = spawn({
            let state = &state;
            move || {
                std::thread::sleep(std::time::Duration::from_millis(100));
                Ok(state.iter().map(|&b| b as u64).sum::<u64>().to_le_bytes().to_vec())
            }
        })
        .unwrap();
        state.fill(2);
        let expected = if cfg!(unix) { 1 << 20 } else { 2 << 20 };
        assert_eq!(seen.wait().0, Ok((expected as u64).to_le_bytes().to_vec()));
    }

    #[test]
    fn an_error_or_a_panic_comes_back_as_an_error() {
        assert_eq!(spawn(|| Err("disk full".into())).unwrap().wait().0, Err("disk full".into()));
        let panicked = spawn(|| panic!("no")).unwrap().wait().0;
        assert_eq!(panicked, Err("the checkpoint writer failed".into()));
    }
}
