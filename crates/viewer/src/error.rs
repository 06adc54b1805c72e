//! Why the viewer could not start or stopped serving.
use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;

/// What stopped [`crate::serve`] or [`crate::serve_farm`].
#[derive(Debug)]
pub enum ViewerError {
    /// The farm's plan or its tiles could not be used.
    Farm(crescendo_farm::FarmError),
    /// The plan has no frame `frame`: it has `frames`.
    NoFrame {
        /// The frame asked for.
        frame: usize,
        /// The frames the plan has.
        frames: usize,
    },
    /// The farm frame's scene does not read.
    Scene(crescendo_scene::SceneError),
    /// The address could not be listened on.
    Listen {
        /// The address.
        addr: SocketAddr,
        /// Why.
        error: io::Error,
    },
    /// A folder could not be watched for changes.
    Watch {
        /// The folder.
        folder: PathBuf,
        /// Why.
        error: notify::Error,
    },
    /// The server failed while it ran (or could not start its runtime).
    Serve(io::Error),
}

impl fmt::Display for ViewerError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            ViewerError::Farm(e) => write!(f, "{e}"),
            ViewerError::NoFrame { frame, frames } => {
                write!(f, "frame {frame}: the plan has frames 0 to {}", frames.saturating_sub(1))
            }
            ViewerError::Scene(e) => write!(f, "{e}"),
            ViewerError::Listen { addr, error } => write!(f, "cannot listen on {addr}: {error}"),
            ViewerError::Watch { folder, error } => write!(f, "cannot watch {}: {error}", folder.display()),
            ViewerError::Serve(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for ViewerError {}
