"""Webhooks: subscriptions, the event outbox, signed deliveries with retries, and the delivery log."""
