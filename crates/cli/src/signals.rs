//! SIGINT, SIGTERM and SIGHUP end a run the same way (SPEC §5): a flag the simulation and every
//! output stage poll, and the signal's number for the exit code 128 + signal. A second signal
//! while the first is being answered ends the process at once with the same code.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// The signals visforce answers.
const HANDLED: [i32; 3] = [SIGINT, SIGTERM, SIGHUP];

/// The interrupt state shared by every part of a command.
#[derive(Debug, Clone)]
pub struct Interrupt {
    flag: Arc<AtomicBool>,
    signal: Arc<AtomicUsize>,
}

impl Interrupt {
    /// A flag no signal sets (tests, and the fallback when handlers cannot be installed).
    pub fn never() -> Self {
        Self {
            flag: Arc::new(AtomicBool::new(false)),
            signal: Arc::new(AtomicUsize::new(0)),
        }
    }

    /// The flag the simulation polls.
    pub fn flag(&self) -> &AtomicBool {
        &self.flag
    }

    /// Whether a signal has arrived.
    pub fn is_set(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// 128 + the signal that arrived (130 SIGINT, 143 SIGTERM, 129 SIGHUP); 130 when the flag
    /// was set without one.
    pub fn exit_code(&self) -> u8 {
        let signal = self.signal.load(Ordering::Relaxed);
        u8::try_from(128 + if signal == 0 { 2 } else { signal }).unwrap_or(130)
    }
}

/// Installs the handlers once per process and returns the shared state.
pub fn install() -> Interrupt {
    static INSTALLED: OnceLock<Interrupt> = OnceLock::new();
    INSTALLED
        .get_or_init(|| {
            let interrupt = Interrupt::never();
            for signal in HANDLED {
                let code = 128 + signal;
                // Registered first, so it sees the flag as the previous signal left it: set
                // means this is the second signal.
                let _ = signal_hook::flag::register_conditional_shutdown(
                    signal,
                    code,
                    Arc::clone(&interrupt.flag),
                );
                let _ = signal_hook::flag::register_usize(
                    signal,
                    Arc::clone(&interrupt.signal),
                    signal as usize,
                );
                let _ = signal_hook::flag::register(signal, Arc::clone(&interrupt.flag));
            }
            interrupt
        })
        .clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_codes_are_128_plus_the_signal() {
        let i = Interrupt::never();
        assert_eq!(i.exit_code(), 130);
        for (signal, code) in [(SIGINT, 130), (SIGTERM, 143), (SIGHUP, 129)] {
            i.signal.store(signal as usize, Ordering::Relaxed);
            assert_eq!(i.exit_code(), code);
        }
    }
}
