//! Ctrl-C during `dqaas run`: say what is saved and how to resume, instead of dying
//! silently.

use dqaas::runner::progress::TALLY;
use std::path::PathBuf;

/// On SIGINT, prints how many jobs finished (their results are written atomically, so
/// they stay) and that rerunning the command resumes, then exits with status 130 (the
/// shell's code for a SIGINT).
pub fn explain_on_interrupt(out: PathBuf) {
    let installed = ctrlc::set_handler(move || {
        let (total, finished, skipped) = TALLY.snapshot();
        eprintln!(
            "\ninterrupted: {finished} of {total} jobs finished in this run ({skipped} had finished before); \
             their results are saved under {}. The running jobs (and any demonstrations being \
             generated) are lost. Rerun the same command to resume: finished jobs are skipped.",
            out.display()
        );
        std::process::exit(130);
    });
    // Without a handler Ctrl-C still stops the run, only without the explanation.
    if let Err(e) = installed {
        eprintln!("warning: cannot handle Ctrl-C ({e}); it will stop the run without a summary");
    }
}
