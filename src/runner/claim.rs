//! One run per job at a time: before a job runs, its run claims it with a file holding the
//! process id (`<experiment>/claims/<id>`, created exclusively). A second run of the same
//! experiment leaves claimed jobs to their owner and waits for them; a claim whose process
//! is gone (a killed run) is stale and taken over.

use super::store::Store;
use std::io::Write;
use std::path::PathBuf;

/// A held claim; released (its file removed) when dropped.
pub struct Claim {
    file: PathBuf,
}

impl Drop for Claim {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.file);
        // The folder goes with its last claim (an empty folder says nothing).
        if let Some(dir) = self.file.parent() {
            let _ = std::fs::remove_dir(dir);
        }
    }
}

/// Whether process `pid` is alive (Linux: `/proc/<pid>` exists; elsewhere assumed alive,
/// so a killed run's claims are removed by hand there: `<experiment>/claims/`).
fn alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        std::path::Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

/// The live process other than this one that holds job `id`'s claim, if any (0 for a
/// claim just created, whose process id is not written yet).
pub fn holder(store: &Store, id: &str) -> Option<u32> {
    let file = store.dir.join("claims").join(id);
    let text = std::fs::read_to_string(&file).ok()?;
    match text.trim().parse::<u32>() {
        Ok(pid) => (pid != std::process::id() && alive(pid)).then_some(pid),
        // Being written (a claim is created, then its pid written): held for a moment.
        Err(_) => {
            let age = std::fs::metadata(&file).and_then(|m| m.modified()).ok()?;
            (age.elapsed().unwrap_or_default() < std::time::Duration::from_secs(5)).then_some(0)
        }
    }
}

/// Claims job `id` of `store` for this process: `Ok(None)` when another live run holds
/// it (`Err` only for a file that cannot be written).
pub fn claim(store: &Store, id: &str) -> std::io::Result<Option<Claim>> {
    let dir = store.dir.join("claims");
    std::fs::create_dir_all(&dir)?;
    let file = dir.join(id);
    loop {
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&file)
        {
            Ok(mut f) => {
                write!(f, "{}", std::process::id())?;
                return Ok(Some(Claim { file }));
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                if holder(store, id).is_some() {
                    return Ok(None);
                }
                // Stale (its run is gone) or ours: take it over.
                std::fs::remove_file(&file).or_else(|e| match e.kind() {
                    std::io::ErrorKind::NotFound => Ok(()),
                    _ => Err(e),
                })?;
            }
            // The folder went with another run's last claim: make it again.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => std::fs::create_dir_all(&dir)?,
            Err(e) => return Err(e),
        }
    }
}

/// Claims `name` of `store` like [`claim`], waiting while another live run holds it
/// (`on_wait` is told its pid once): a step of one run at a time per experiment, such
/// as the Slurm executor's submission.
pub fn claim_waiting(
    store: &Store,
    name: &str,
    on_wait: &mut dyn FnMut(u32),
) -> std::io::Result<Claim> {
    let mut told = false;
    loop {
        if let Some(c) = claim(store, name)? {
            return Ok(c);
        }
        if !std::mem::replace(&mut told, true) {
            on_wait(holder(store, name).unwrap_or(0));
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claim_held_by_a_live_process_is_waited_for_then_taken() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store {
            dir: dir.path().to_path_buf(),
        };
        let mut other = std::process::Command::new("sleep")
            .arg("1")
            .spawn()
            .unwrap();
        std::fs::create_dir_all(dir.path().join("claims")).unwrap();
        std::fs::write(dir.path().join("claims/submit"), other.id().to_string()).unwrap();
        assert_eq!(holder(&store, "submit"), Some(other.id()));
        let start = std::time::Instant::now();
        let (mut waited_for, reaper) = (None, std::thread::spawn(move || other.wait()));
        let held = claim_waiting(&store, "submit", &mut |pid| waited_for = Some(pid)).unwrap();
        reaper.join().unwrap().unwrap();
        assert!(start.elapsed() >= std::time::Duration::from_millis(500));
        assert!(waited_for.is_some_and(|p| p > 0));
        assert_eq!(holder(&store, "submit"), None, "ours now");
        drop(held);
        assert!(
            !dir.path().join("claims").exists(),
            "released with its folder"
        );
    }
}
