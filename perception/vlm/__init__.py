"""The vision-language model wing: the client, its prompts, backends and the readers of its answers.

Import from the module that defines a name (``perception.vlm.client.Vlm``,
``perception.vlm.parse_locate.parse_locate``, ...); this package re-exports nothing.
"""
