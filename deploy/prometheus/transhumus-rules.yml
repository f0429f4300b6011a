# Alerting rules for the mesh's /metrics (the `metrics` binary, services/recorder). Load them with
# `rule_files: [transhumus-rules.yml]` in prometheus.yml; `promtool check rules` checks this file
# (tests/tests/blackbox.rs does).
groups:
  - name: transhumus
    rules:
      - alert: TreeNotSeen
        expr: transhumus_host_seconds_since_seen > 30
        labels:
          severity: page
        annotations:
          summary: "tree {{ $labels.host }}: its AGV has not been seen for more than 30 s"
      - alert: LocalisationLost
        expr: transhumus_host_loc_lost == 1
        labels:
          severity: page
        annotations:
          summary: "tree {{ $labels.host }}: localisation lost (uwb)"
      - alert: TrajectorySilent
        expr: transhumus_seconds_since_last_frame > 5 or transhumus_seconds_since_last_frame < 0
        for: 10s
        labels:
          severity: page
        annotations:
          summary: "no state from the trajectory for more than 5 s"
      - alert: TreeStopped
        expr: transhumus_host_stop == 1
        labels:
          severity: info
        annotations:
          summary: "tree {{ $labels.host }} is stopped"
