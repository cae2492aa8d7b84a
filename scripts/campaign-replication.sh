#!/usr/bin/env bash
# The replication campaign (issue 28): scripts/campaign.sh replication, kept under its old name.
#   scripts/campaign-replication.sh run HH:MM [-j N] | export | report | status
exec "$(dirname "$0")/campaign.sh" replication "$@"
