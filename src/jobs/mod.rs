//! Jobs: a whole command's work as one call that reads its inputs and writes a result folder
//! atomically ([`compose::run`] for `scores compose`). The layers below know nothing of files
//! of results; the CLI only parses flags into a job.

pub mod compose;
