"""The testbed's second family, *conventions the state erases*: a handover counter only the partner's
convention names (kitchens, partners, scripted cooks, belief, history tokens, team data)."""
