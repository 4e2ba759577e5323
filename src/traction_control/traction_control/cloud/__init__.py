"""Cloud friction service and the vehicle-side client (Zenoh, no ROS).

Connected vehicles act as moving friction sensors (paper, introduction): they put
their mu observations to a cloud service, which fuses them into a map per road and
wheel track and serves it, signed, to vehicles approaching that road.

Modules:
    keys: the key expressions (``traction/friction/<road>/{map,updates,obs/<vehicle>}``).
    schema: the versioned JSON payloads and their range checks.
    fusion: the confidence- and age-weighted, decaying fusion rule; cell size.
    store: the SQLite store (WAL, committed before acknowledging).
    signing: Ed25519 signed envelopes for maps and updates.
    service: the service (``traction cloud serve``).
    mapping: service runs -> :class:`traction_control.friction.map.FrictionMap`.
    client: the vehicle side (fetch, follow, verify, upload).
    zenoh_config: JSON5 configs of ``config/zenoh/`` with TLS, credentials and ACL.
    make_certs: CA, router certificates, credentials and the map signing key.
    cli: ``traction cloud serve | router | certs | stats``.

Security, deployment and sharding are described in ``config/zenoh/README.md``.
"""
