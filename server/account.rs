//! Accounts: roles, password hashing and the random secrets behind sessions and API tokens.
//! Pure: no HTTP, no SQL.

use std::fmt;
use std::str::FromStr;

use argon2::Argon2;
use argon2::password_hash::{PasswordHash, PasswordHasher, PasswordVerifier, SaltString};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::study::Invalid;

/// What an account may do. Admins see every study; the others only the studies they are
/// members of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Admin,
    Experimenter,
    Annotator,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Admin, Role::Experimenter, Role::Annotator];

    pub fn as_str(self) -> &'static str {
        match self {
            Role::Admin => "admin",
            Role::Experimenter => "experimenter",
            Role::Annotator => "annotator",
        }
    }

    /// Experimenters and admins run studies; annotators only label videos.
    pub fn runs_studies(self) -> bool {
        matches!(self, Role::Admin | Role::Experimenter)
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Role {
    type Err = Invalid;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Role::ALL
            .into_iter()
            .find(|r| r.as_str() == s.trim())
            .ok_or_else(|| Invalid::new("role", "must be admin, experimenter or annotator"))
    }
}

/// What an API token may do.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Scope {
    /// Whatever its owner may do, except make more tokens.
    #[default]
    Full,
    /// Download, predict with and stream the models of the studies the token names, and
    /// nothing else: what a robot needs.
    Inference,
}

impl Scope {
    pub const ALL: [Scope; 2] = [Scope::Full, Scope::Inference];

    pub fn as_str(self) -> &'static str {
        match self {
            Scope::Full => "full",
            Scope::Inference => "inference",
        }
    }
}

impl fmt::Display for Scope {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Scope {
    type Err = Invalid;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Scope::ALL
            .into_iter()
            .find(|r| r.as_str() == s.trim())
            .ok_or_else(|| Invalid::new("scope", "must be full or inference"))
    }
}

/// A password that must not end up in a log line.
#[derive(Clone, Deserialize)]
#[serde(transparent)]
pub struct Password(String);

impl Password {
    pub const MIN_LEN: usize = 10;

    pub fn new(s: impl Into<String>) -> Self {
        Password(s.into())
    }

    pub fn expose(&self) -> &str {
        &self.0
    }

    /// A new random password for accounts made from the shell without one.
    pub fn generate() -> Self {
        Password(random_hex(12))
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        if self.0.chars().count() < Self::MIN_LEN {
            return Err(Invalid::new(
                "password",
                format!("must be at least {} characters", Self::MIN_LEN),
            ));
        }
        Ok(())
    }

    /// Argon2id with the crate's default (OWASP) parameters and a random salt, as a PHC string.
    pub fn hash(&self) -> String {
        let mut salt = [0u8; 16];
        fill_random(&mut salt);
        let salt = SaltString::encode_b64(&salt).expect("16 bytes is a valid salt length");
        Argon2::default()
            .hash_password(self.0.as_bytes(), &salt)
            .expect("argon2 with default parameters cannot fail on a valid salt")
            .to_string()
    }

    pub fn verify(&self, phc: &str) -> bool {
        PasswordHash::new(phc)
            .map(|h| {
                Argon2::default()
                    .verify_password(self.0.as_bytes(), &h)
                    .is_ok()
            })
            .unwrap_or(false)
    }
}

impl fmt::Debug for Password {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Password(***)")
    }
}

/// Lower-cased, trimmed e-mail address with a plausible shape (we never send mail to it; it
/// is a login name people remember).
pub fn normalise_email(raw: &str) -> Result<String, Invalid> {
    let email = raw.trim().to_lowercase();
    let ok = email.len() <= 254
        && email.split_once('@').is_some_and(|(local, domain)| {
            !local.is_empty()
                && domain.contains('.')
                && !domain.starts_with('.')
                && !domain.ends_with('.')
        })
        && !email.chars().any(char::is_whitespace);
    if ok {
        Ok(email)
    } else {
        Err(Invalid::new("email", "is not an e-mail address"))
    }
}

/// An API token as shown once to its owner: `glb_` and 40 hex digits.
pub fn new_api_token() -> String {
    format!("glb_{}", random_hex(20))
}

/// A session cookie value or CSRF token: 32 random bytes as hex.
pub fn new_secret() -> String {
    random_hex(32)
}

/// Secrets are stored only as their SHA-256, so a leaked database grants nothing.
pub fn secret_hash(secret: &str) -> String {
    format!("{:x}", Sha256::digest(secret.as_bytes()))
}

fn random_hex(bytes: usize) -> String {
    let mut buf = vec![0u8; bytes];
    fill_random(&mut buf);
    buf.iter().map(|b| format!("{b:02x}")).collect()
}

fn fill_random(buf: &mut [u8]) {
    getrandom::fill(buf).expect("the operating system's random source is available");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_password_verifies_against_its_own_hash_only() {
        let pw = Password::new("correct horse battery");
        let phc = pw.hash();
        assert!(phc.starts_with("$argon2id$"));
        assert!(pw.verify(&phc));
        assert!(!Password::new("wrong horse battery").verify(&phc));
        assert!(!pw.verify("not a hash"));
    }

    #[test]
    fn two_hashes_of_one_password_differ_by_salt() {
        let pw = Password::new("correct horse battery");
        assert_ne!(pw.hash(), pw.hash());
    }

    #[test]
    fn short_passwords_are_refused() {
        assert_eq!(
            Password::new("short").validate().unwrap_err().field,
            "password"
        );
        assert!(Password::generate().validate().is_ok());
    }

    #[test]
    fn emails_are_normalised_and_checked() {
        assert_eq!(
            normalise_email("  Ada@Example.org ").unwrap(),
            "ada@example.org"
        );
        for bad in [
            "",
            "ada",
            "ada@",
            "@example.org",
            "ada@example",
            "a da@example.org",
        ] {
            assert!(normalise_email(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn roles_parse_from_their_names() {
        for role in Role::ALL {
            assert_eq!(role.as_str().parse::<Role>().unwrap(), role);
        }
        assert!("root".parse::<Role>().is_err());
    }

    #[test]
    fn tokens_are_random_and_hashed_stably() {
        let (a, b) = (new_api_token(), new_api_token());
        assert_ne!(a, b);
        assert_eq!(a.len(), 44);
        assert_eq!(secret_hash(&a), secret_hash(&a));
        assert_ne!(secret_hash(&a), secret_hash(&b));
    }
}
