//! transhumus-ws-bridge (under construction).
