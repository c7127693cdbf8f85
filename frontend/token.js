// The workstation's token in the page: taken from ?token= in its address (and removed
// from it), or asked for with the token form when the API answers 401.

import { hideMessage, hooks, setToken, showMessage } from "./api.js";

export function takeTokenFromUrl() {
  const url = new URL(location.href);
  const token = url.searchParams.get("token");
  if (token) {
    setToken(token);
    url.searchParams.delete("token");
    history.replaceState(null, "", url);
  }
}

hooks.onUnauthorized = () => {
  const form = document.getElementById("token-form");
  form.hidden = false;
  document.getElementById("token-input").focus();
};

document.getElementById("token-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  setToken(document.getElementById("token-input").value.trim());
  document.getElementById("token-form").hidden = true;
  hideMessage();
  showMessage("Token set: repeat the action.", "info");
});
