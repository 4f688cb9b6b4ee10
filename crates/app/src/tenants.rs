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
