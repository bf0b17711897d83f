//! Service configuration: defaults, then `GAZELAB_*` environment variables, then flags
//! (clap resolves the last two in that order).

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::str::FromStr;

#[derive(Debug, Clone, clap::Args)]
pub struct Config {
    /// Folder for the database and uploaded files. Each command declares its own flag for
    /// it, since `serve` and `demo` default to different folders.
    #[arg(skip)]
    pub data_dir: PathBuf,
    /// The database (`postgres://…`); without it, SQLite in the data folder. The command
    /// line's global `--database-url` sets it.
    #[arg(skip)]
    pub database_url: Option<String>,
    /// Where stored files are kept (`s3://bucket/prefix`); without it, the data folder. The
    /// command line's global `--object-store` sets it.
    #[arg(skip)]
    pub object_store: Option<String>,
    /// Address to listen on.
    #[arg(long, env = "GAZELAB_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// Largest accepted upload, in bytes (default 4 GiB).
    #[arg(long, env = "GAZELAB_MAX_UPLOAD_BYTES", default_value_t = 4 << 30)]
    pub max_upload_bytes: u64,
    /// How much text an uploaded `.gz` EyeLink file may inflate to, in bytes (default 4 GiB,
    /// about nine times a two-hour 1000 Hz binocular session); past it the upload is refused.
    #[arg(long, env = "GAZELAB_MAX_DECOMPRESSED_BYTES", default_value_t = crate::eyelink::DEFAULT_MAX_TEXT_BYTES)]
    pub max_decompressed_bytes: u64,
    /// Mark cookies `Secure`; set when gazelab is served over https (behind a proxy).
    #[arg(long, env = "GAZELAB_SECURE_COOKIES", default_value_t = false)]
    pub secure_cookies: bool,
    /// How long a login lasts, in hours.
    #[arg(long, env = "GAZELAB_SESSION_HOURS", default_value_t = 24 * 14)]
    pub session_hours: i64,
    /// A login ends after this many minutes without a request, besides its lifetime.
    #[arg(long, env = "GAZELAB_SESSION_IDLE_MINUTES", default_value_t = 120)]
    pub session_idle_minutes: i64,
    /// Failed logins allowed per account (and five times that per address) in 15 minutes.
    #[arg(long, env = "GAZELAB_LOGIN_ATTEMPTS", default_value_t = 5)]
    pub login_attempts: u32,
    /// A recording is flagged as poor when fewer of its frames than this share have gaze.
    #[arg(long, env = "GAZELAB_QUALITY_MIN_VALID_FRAMES", default_value_t = 0.75)]
    pub quality_min_valid_frames: f64,
    /// … or when its validation error (degrees) is above this.
    #[arg(
        long,
        env = "GAZELAB_QUALITY_MAX_VALIDATION_DEG",
        default_value_t = 1.0
    )]
    pub quality_max_validation_deg: f64,
    /// Questionnaire submissions allowed per client address and minute (0: no limit).
    #[arg(long, env = "GAZELAB_SURVEY_POSTS_PER_MINUTE", default_value_t = 600)]
    pub survey_posts_per_minute: u32,
    /// Job workers inside the server (training runs); 0 leaves jobs to `gazelab worker`.
    #[arg(long, env = "GAZELAB_WORKERS", default_value_t = 1)]
    pub workers: usize,
    /// Proxies whose `X-Forwarded-For` or `Forwarded` header names the client (CIDRs,
    /// comma-separated, e.g. `127.0.0.1/32,10.0.0.0/8`); from any other peer the headers
    /// are ignored, so that nobody can choose the address the limits count them under.
    #[arg(long, env = "GAZELAB_TRUSTED_PROXIES", value_delimiter = ',')]
    pub trusted_proxies: Vec<Cidr>,
    /// Which header of a trusted proxy names the client: the one the proxy sets, since a
    /// proxy passes the client's own copy of the other through and the client would choose
    /// its address. `x-forwarded-for` (most proxies' default), `forwarded` (RFC 7239), or
    /// `auto`: `Forwarded` where a request has one, else `X-Forwarded-For`, only for a
    /// proxy that sets the one and strips the other.
    #[arg(long, env = "GAZELAB_PROXY_HEADER", value_enum, default_value_t = ProxyHeader::XForwardedFor)]
    pub proxy_header: ProxyHeader,
    /// The longest one inference call may take, in milliseconds; past it the call is
    /// stopped and refused (503), and a model stopped three times in a row is refused from
    /// then on.
    #[arg(long, env = "GAZELAB_INFERENCE_TIMEOUT_MS", default_value_t = 5000)]
    pub inference_timeout_ms: u64,
    /// Models whose ONNX Runtime sessions stay in memory; the least recently used beyond
    /// this are dropped and loaded again when next asked.
    #[arg(long, env = "GAZELAB_RESIDENT_MODELS", default_value_t = 16)]
    pub resident_models: usize,
    /// The ONNX Runtime library (libonnxruntime.so.1.31.1) for the inference endpoints;
    /// without it, ORT_DYLIB_PATH, beside the executable, then .onnxruntime/.
    #[arg(long, env = "GAZELAB_ONNXRUNTIME")]
    pub onnxruntime: Option<PathBuf>,
    /// The address respondents reach this server at (`https://survey.lab.example`), for
    /// the public links' QR codes; without it, the address the experimenter's page was
    /// opened at.
    #[arg(long, env = "GAZELAB_PUBLIC_URL")]
    pub public_url: Option<String>,
}

impl Config {
    /// What the inference calls of this process are allowed.
    pub fn inference_bounds(&self) -> crate::infer::Bounds {
        crate::infer::Bounds {
            call: std::time::Duration::from_millis(self.inference_timeout_ms.max(1)),
            resident: self.resident_models.max(1),
            ..Default::default()
        }
    }

    /// The same settings over another data folder.
    pub fn in_dir(mut self, data_dir: PathBuf) -> Config {
        self.data_dir = data_dir;
        self
    }

    /// Defaults for a data folder: the flags' own defaults (stated once, in the attributes
    /// above), with the environment ignored so that a test's configuration is its own.
    pub fn for_data_dir(data_dir: PathBuf) -> Config {
        use clap::{Args, FromArgMatches};
        let command =
            Config::augment_args(clap::Command::new("gazelab")).mut_args(|arg| arg.env(None));
        let matches = command
            .try_get_matches_from(["gazelab"])
            .expect("every setting has a default");
        Config::from_arg_matches(&matches)
            .expect("the defaults are valid settings")
            .in_dir(data_dir)
    }
}

/// The header a trusted proxy names the client in (`--proxy-header`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ProxyHeader {
    /// `Forwarded` (RFC 7239) where the request has one, else `X-Forwarded-For`.
    Auto,
    /// Only `Forwarded`.
    Forwarded,
    /// Only `X-Forwarded-For`.
    XForwardedFor,
}

/// A block of addresses, `10.0.0.0/8` or `::1/128` (a bare address is the block of one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cidr {
    network: IpAddr,
    prefix: u8,
}

impl Cidr {
    pub fn contains(&self, ip: IpAddr) -> bool {
        let ip = match ip {
            IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(ip, IpAddr::V4),
            v4 => v4,
        };
        match (self.network, ip) {
            (IpAddr::V4(net), IpAddr::V4(ip)) => {
                let mask = u32::MAX
                    .checked_shl(32 - u32::from(self.prefix))
                    .unwrap_or(0);
                u32::from(net) & mask == u32::from(ip) & mask
            }
            (IpAddr::V6(net), IpAddr::V6(ip)) => {
                let mask = u128::MAX
                    .checked_shl(128 - u32::from(self.prefix))
                    .unwrap_or(0);
                u128::from(net) & mask == u128::from(ip) & mask
            }
            _ => false,
        }
    }
}

impl FromStr for Cidr {
    type Err = String;
    fn from_str(text: &str) -> Result<Cidr, String> {
        let bad = || format!("'{text}' is not an address or a CIDR block such as 10.0.0.0/8");
        let (address, prefix) = text.trim().split_once('/').unwrap_or((text.trim(), ""));
        let network: IpAddr = address.parse().map_err(|_| bad())?;
        let bits = if network.is_ipv4() { 32 } else { 128 };
        let prefix = if prefix.is_empty() {
            bits
        } else {
            prefix.parse().ok().filter(|p| *p <= bits).ok_or_else(bad)?
        };
        Ok(Cidr { network, prefix })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_the_flags_defaults() {
        let c = Config::for_data_dir("here".into());
        assert_eq!(c.data_dir, PathBuf::from("here"));
        assert_eq!(c.workers, 1);
        assert_eq!(c.bind, SocketAddr::from(([127, 0, 0, 1], 8080)));
        assert_eq!(c.max_upload_bytes, 4 << 30);
        assert_eq!(c.survey_posts_per_minute, 600);
        assert!(c.trusted_proxies.is_empty() && c.onnxruntime.is_none());
    }

    #[test]
    fn blocks_hold_their_addresses_and_no_others() {
        let ten: Cidr = "10.0.0.0/8".parse().unwrap();
        assert!(ten.contains("10.200.3.4".parse().unwrap()));
        assert!(!ten.contains("11.0.0.1".parse().unwrap()));
        assert!(
            ten.contains("::ffff:10.1.1.1".parse().unwrap()),
            "IPv4 mapped into IPv6"
        );
        let one: Cidr = "127.0.0.1".parse().unwrap();
        assert!(
            one.contains("127.0.0.1".parse().unwrap())
                && !one.contains("127.0.0.2".parse().unwrap())
        );
        let all: Cidr = "::/0".parse().unwrap();
        assert!(all.contains("2001:db8::1".parse().unwrap()));
        assert!("10.0.0.0/33".parse::<Cidr>().is_err() && "proxy".parse::<Cidr>().is_err());
    }
}
