// The operator page refreshes itself: every data-refresh-s seconds it fetches /ui/live (the page's
// live part, rendered by the server) and swaps it in. The profile picture costs the server a second
// or two, so it is asked for again only when the latest dump has changed.
"use strict";

(function () {
  const period = 1000 * Number(document.body.dataset.refreshS || 5);
  const live = document.getElementById("live");
  const picture = document.getElementById("profile");
  const pictureLink = document.getElementById("profile-link");
  const pictureHint = document.getElementById("profile-hint");
  const connection = document.getElementById("connection");

  function clock() {
    return new Date().toISOString().slice(11, 19) + " UTC";
  }

  function showPicture(dumpId) {
    if (picture.dataset.dumpId === dumpId) {
      return;
    }
    picture.dataset.dumpId = dumpId;
    picture.hidden = pictureHint.hidden = !dumpId;
    if (!dumpId) { // every dump is void: no bed to draw
      picture.removeAttribute("src");
      pictureLink.removeAttribute("href");
      picture.alt = "burden profile of the latest dump";
      return;
    }
    picture.alt = "burden profile after dump " + dumpId;
    picture.src = pictureLink.href = "/v1/dumps/" + encodeURIComponent(dumpId) + "/plot.png";
  }

  // Figures that could not be refreshed no longer say whether the service is ready.
  function readinessUnknown() {
    const badge = document.getElementById("readiness");
    if (badge) {
      badge.textContent = "unknown";
      badge.className = "badge unknown";
    }
  }

  // Why the service refused (a damaged log, a storage fault): it is up, but its figures are not.
  async function reason(answer) {
    try {
      return ": " + (await answer.json()).detail[0].reason;
    } catch (error) {
      return "";
    }
  }

  async function refresh() {
    try {
      const answer = await fetch("/ui/live", { cache: "no-store" }).catch((error) => {
        throw new Error("service unreachable (" + error.message + ")");
      });
      if (!answer.ok) {
        throw new Error("service answered HTTP " + answer.status + (await reason(answer)));
      }
      live.innerHTML = await answer.text();
      showPicture(live.querySelector(".live").dataset.latestDump);
      connection.textContent = "refreshed " + clock() + ", every " + period / 1000 + " s";
      connection.classList.remove("down");
    } catch (error) {
      connection.textContent = error.message + " at " + clock() + "; the figures below are older";
      connection.classList.add("down");
      readinessUnknown();
    }
    setTimeout(refresh, period);
  }

  setTimeout(refresh, period);
})();
