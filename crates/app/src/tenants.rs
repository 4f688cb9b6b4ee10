//! Tenants: who is calling, and which sessions are theirs.

use crate::{HubError, validate_name};

/// Who is calling: the tenant whose sessions a call may see, and whether it
/// may manage ontologies. Without authentication every call is
/// [`Caller::local`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Caller {
    /// Tenant name (`[A-Za-z0-9_.-]`, no `:`).
    pub tenant: String,
    /// May load and delete ontologies.
    pub admin: bool,
}

/// The tenant of unauthenticated, local use.
pub const DEFAULT_TENANT: &str = "default";

impl Caller {
    /// The single local tenant, with admin rights (authentication off).
    pub fn local() -> Caller {
        Caller { tenant: DEFAULT_TENANT.to_string(), admin: true }
    }

    /// The internal key of one of this tenant's sessions: the id itself for
    /// the default tenant, `tenant:id` otherwise (`:` is never in a name),
    /// so tenants have separate id spaces and graphs.
    pub fn session_key(&self, id: &str) -> Result<String, HubError> {
        validate_name("session_id", id)?;
        Ok(if self.tenant == DEFAULT_TENANT { id.to_string() } else { format!("{}:{id}", self.tenant) })
    }

    pub(crate) fn owns(&self, key: &str) -> bool {
        match key.split_once(':') {
            Some((t, _)) => t == self.tenant,
            None => self.tenant == DEFAULT_TENANT,
        }
    }

    pub(crate) fn require_admin(&self, what: &str) -> Result<(), HubError> {
        if self.admin {
            Ok(())
        } else {
            Err(HubError::PermissionDenied(format!(
                "{what} needs the admin scope; tenant {:?} does not have it",
                self.tenant
            )))
        }
    }
}

/// The tenant a session key belongs to.
pub(crate) fn tenant_of(key: &str) -> &str {
    key.split_once(':').map(|(t, _)| t).unwrap_or(DEFAULT_TENANT)
}

/// The id a caller knows a session by (its key without the tenant).
pub fn public_id(key: &str) -> &str {
    key.split_once(':').map(|(_, id)| id).unwrap_or(key)
}

/// API tokens → callers. Only SHA-256 digests of the tokens are kept, so
/// the tokens themselves are never in memory after loading, nor in logs.
#[derive(Clone, Default)]
pub struct Tokens {
    by_digest: std::collections::HashMap<[u8; 32], Caller>,
}

impl std::fmt::Debug for Tokens {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Tokens({} tokens)", self.by_digest.len())
    }
}

/// A malformed tokens file.
#[derive(Debug, thiserror::Error)]
pub enum TokensError {
    /// A line is not `TOKEN TENANT [admin]`.
    #[error("tokens line {line}: {problem}")]
    Line {
        /// 1-based line number.
        line: usize,
        /// What is wrong (never the token itself).
        problem: String,
    },
    /// No token at all.
    #[error("the tokens file has no tokens")]
    Empty,
}

fn digest(token: &str) -> [u8; 32] {
    use sha2::Digest;
    sha2::Sha256::digest(token.as_bytes()).into()
}

impl Tokens {
    /// Parse `TOKEN TENANT [admin]` lines (`#` comments, blank lines and
    /// `;` as a line separator allowed). Tokens are at least 16 characters;
    /// tenants are names of `[A-Za-z0-9_.-]`.
    pub fn parse(text: &str) -> Result<Tokens, TokensError> {
        let mut by_digest = std::collections::HashMap::new();
        for (i, line) in text.split(['\n', ';']).enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let bad = |problem: &str| TokensError::Line { line: i + 1, problem: problem.to_string() };
            let parts: Vec<&str> = line.split_whitespace().collect();
            let (token, tenant, admin) = match parts.as_slice() {
                [t, n] => (*t, *n, false),
                [t, n, "admin"] => (*t, *n, true),
                _ => return Err(bad("expected TOKEN TENANT [admin]")),
            };
            if token.len() < 16 {
                return Err(bad("token shorter than 16 characters"));
            }
            crate::validate_name("tenant", tenant).map_err(|e| bad(&e.to_string()))?;
            by_digest.insert(digest(token), Caller { tenant: tenant.to_string(), admin });
        }
        if by_digest.is_empty() {
            return Err(TokensError::Empty);
        }
        Ok(Tokens { by_digest })
    }

    /// The caller a token stands for, if it is one of these.
    pub fn caller(&self, token: &str) -> Option<Caller> {
        self.by_digest.get(&digest(token)).cloned()
    }
}

/// The caller of a request from its `authorization` header's value, as
/// both faces (gRPC metadata, HTTP headers) carry it: `Bearer TOKEN`.
/// Without tokens (authentication off) every request is
/// [`Caller::local`]; with them, a missing or unknown token is refused
/// with the reason (never the token).
pub fn authenticate(tokens: Option<&Tokens>, authorization: Option<&str>) -> Result<Caller, &'static str> {
    let Some(tokens) = tokens else {
        return Ok(Caller::local());
    };
    let token = authorization.and_then(|v| v.strip_prefix("Bearer ")).ok_or("missing authorization: Bearer <token>")?;
    tokens.caller(token.trim()).ok_or("unknown API token")
}
