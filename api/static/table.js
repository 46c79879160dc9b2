// Filter and sort for tables: an <input class="table-filter" data-table="ID"> keeps the rows whose
// text contains every word typed; a click on a header of table.sortable sorts by that column
// (numbers as numbers, again: the other way).
"use strict";
(function () {
  function cellValue(row, i) {
    const t = row.cells[i] ? row.cells[i].textContent.trim() : "";
    const n = Number(t);
    return t !== "" && Number.isFinite(n) ? n : t.toLowerCase();
  }

  function sortBy(table, i, th) {
    const body = table.tBodies[0];
    const dir = th.dataset.sort === "asc" ? -1 : 1;
    for (const h of table.tHead.rows[0].cells) delete h.dataset.sort;
    th.dataset.sort = dir === 1 ? "asc" : "desc";
    const rows = Array.from(body.rows);
    rows.sort((a, b) => {
      const x = cellValue(a, i), y = cellValue(b, i);
      if (typeof x === typeof y) return (x < y ? -1 : x > y ? 1 : 0) * dir;
      return (typeof x === "number" ? -1 : 1) * dir;  // numbers before text
    });
    body.append(...rows);
  }

  document.addEventListener("DOMContentLoaded", () => {
    for (const table of document.querySelectorAll("table.sortable")) {
      Array.from(table.tHead.rows[0].cells).forEach((th, i) => {
        th.classList.add("sort");
        th.addEventListener("click", () => sortBy(table, i, th));
      });
    }
    for (const input of document.querySelectorAll("input.table-filter")) {
      const table = document.getElementById(input.dataset.table);
      input.addEventListener("input", () => {
        const words = input.value.toLowerCase().split(/\s+/).filter(Boolean);
        for (const row of table.tBodies[0].rows) {
          const text = row.textContent.toLowerCase();
          row.hidden = !words.every(w => text.includes(w));
        }
      });
    }
  });
})();
